//! Scoring one sequence as a method's predictions arrive, block by block.

use crate::error::{fail, RunError};
use crate::figures::FigureData;
use crate::truth::Truth;
use std::collections::VecDeque;
use std::sync::Arc;
use you2me_core::format::SequenceMeta;
use you2me_core::PersonCentricPose;
use you2me_eval::{ErrorSpill, PredictedPoses, Protocol, ScoredSequence, SequenceScorer};

/// Scores one sequence under every protocol as its predictions arrive, block by block, and
/// gathers the report's figure data when asked to.
pub(crate) struct SequenceEval {
    sequence: String,
    scorers: Vec<SequenceScorer>,
    pub figures: Option<FigureData>,
}

impl SequenceEval {
    pub fn new(
        meta: &SequenceMeta,
        protocols: &[Protocol],
        widths: &you2me_eval::ShoulderWidths,
        fallback: Option<&PersonCentricPose>,
        spills: &[Arc<ErrorSpill>],
        figures: Option<&str>,
    ) -> Result<Self, RunError> {
        let scorers = protocols
            .iter()
            .zip(spills)
            .map(|(p, spill)| {
                SequenceScorer::new(
                    meta.capture,
                    &meta.sequence,
                    meta.activity,
                    *p,
                    widths,
                    fallback,
                    Some(spill.clone()),
                )
            })
            .collect::<Result<_, _>>()?;
        Ok(SequenceEval {
            sequence: meta.sequence.clone(),
            scorers,
            figures: figures.map(|method| FigureData::new(meta, method)),
        })
    }

    /// One block of the sequence with its predictions (in person-centric coordinates from
    /// every method here; for `external`, in the coordinates the user declared).
    pub fn push(&mut self, block: &Truth, poses: PredictedPoses) -> Result<(), RunError> {
        if poses.len() != block.frames() {
            fail!(
                "{}: the method predicted {} frames for {} (frames {}..)",
                self.sequence,
                poses.len(),
                block.frames(),
                block.first_frame + 1
            );
        }
        for s in &mut self.scorers {
            s.push(
                &block.wearer_released,
                block.wearer_confidence.as_deref(),
                &poses,
            )?;
        }
        match (&mut self.figures, &poses) {
            (Some(f), PredictedPoses::PersonCentric(pc)) => f.push(block, pc),
            // predictions in capture coordinates have no person-centric view to draw
            (figures, PredictedPoses::Capture(_)) => *figures = None,
            (None, PredictedPoses::PersonCentric(_)) => {}
        }
        Ok(())
    }

    /// Poses of the oldest frames not scored yet, as a stepper hands them out, scored against
    /// the blocks `waiting` for them (a block answered in part keeps its other frames).
    pub fn push_answers(
        &mut self,
        waiting: &mut VecDeque<Truth>,
        mut poses: Vec<PersonCentricPose>,
    ) -> Result<(), RunError> {
        loop {
            let Some(front) = waiting.front_mut() else {
                if poses.is_empty() {
                    return Ok(());
                }
                fail!(
                    "{}: the method predicted {} poses more than the sequence has frames",
                    self.sequence,
                    poses.len()
                );
            };
            let n = poses.len().min(front.frames());
            if n == 0 && front.frames() > 0 {
                return Ok(());
            }
            let now: Vec<PersonCentricPose> = poses.drain(..n).collect();
            if n == front.frames() {
                let Some(block) = waiting.pop_front() else {
                    return Ok(());
                };
                self.push(&block, PredictedPoses::PersonCentric(now))?;
            } else {
                let answered = front.split_front(n);
                self.push(&answered, PredictedPoses::PersonCentric(now))?;
            }
        }
    }

    pub fn finish(
        self,
        scored: &mut [Vec<ScoredSequence>],
        extras: &mut you2me_reports::Extras,
    ) -> Result<(), RunError> {
        for (s, out) in self.scorers.into_iter().zip(scored.iter_mut()) {
            out.push(s.finish()?);
        }
        if let Some(f) = self.figures {
            f.finish(extras);
        }
        Ok(())
    }
}
