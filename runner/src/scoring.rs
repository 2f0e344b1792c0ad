//! Scoring one sequence as a method's predictions arrive, block by block.

use crate::error::{fail, RunError};
use crate::figures::FigureData;
use crate::truth::Truth;
use std::collections::VecDeque;
use std::sync::Arc;
use you2me_core::format::{ImageStream, SequenceMeta};
use you2me_core::frame::BodyFrame;
use you2me_core::{Capture, PersonCentricPose, ReleasedPose};
use you2me_eval::{ErrorSpill, PredictedPoses, Protocol, ScoredSequence, SequenceScorer};
use you2me_viewer::PredictionsMcap;

/// Scores one sequence under every protocol as its predictions arrive, block by block, and
/// gathers the report's figure data and writes its predictions file when asked to.
pub(crate) struct SequenceEval {
    sequence: String,
    capture: Capture,
    scorers: Vec<SequenceScorer>,
    pub figures: Option<FigureData>,
    pub mcap: Option<McapOut>,
}

/// A predictions file being written, and the sequence's frames it shows beside the skeletons.
pub(crate) struct McapOut {
    pub file: PredictionsMcap,
    pub images: Option<ImageStream>,
}

/// A prediction in the truth's person-centric frame (capture-frame predictions of `external`
/// go through the truth's body frame, as scoring maps them); NaN where that frame is undefined.
fn drawn_prediction(
    capture: Capture,
    truth: &ReleasedPose,
    poses: &PredictedPoses,
    f: usize,
) -> PersonCentricPose {
    match poses {
        PredictedPoses::PersonCentric(pc) => pc[f].clone(),
        PredictedPoses::Capture(released) => match BodyFrame::of_pose(capture, truth) {
            Ok(frame) => frame.apply_pose(&released[f]),
            Err(_) => PersonCentricPose::missing(released[f].len()),
        },
    }
}

/// The mean of the finite values of `row` at `joints`; NaN when there is none.
fn mean_of(row: &[f64], joints: impl Iterator<Item = usize>) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for j in joints {
        if let Some(v) = row.get(j).filter(|v| v.is_finite()) {
            sum += v;
            n += 1;
        }
    }
    if n == 0 {
        f64::NAN
    } else {
        sum / n as f64
    }
}

impl SequenceEval {
    pub fn new(
        meta: &SequenceMeta,
        protocols: &[Protocol],
        widths: &you2me_eval::ShoulderWidths,
        fallback: Option<&PersonCentricPose>,
        spills: &[Arc<ErrorSpill>],
        figures: Option<&str>,
        mcap: Option<McapOut>,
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
            capture: meta.capture,
            scorers,
            figures: figures.map(|method| FigureData::new(meta, method)),
            mcap,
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
        if let Some(out) = &mut self.mcap {
            for f in 0..block.frames() {
                let frame = (block.first_frame + f + 1) as u32;
                let jpeg = match &mut out.images {
                    Some(images) => Some(images.next_frame()?),
                    None => None,
                };
                let drawn = drawn_prediction(self.capture, &block.wearer_released[f], &poses, f);
                out.file
                    .frame(frame, &block.wearer_pc[f], &drawn, jpeg.as_deref())?;
            }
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
        if let Some(mcap) = self.mcap {
            let joints = self.capture.joint_set();
            let mut file = mcap.file;
            for s in scored.iter().filter_map(|v| v.last()) {
                let errors = s.errors_cm().to_vec().map_err(|e| {
                    RunError::Invalid(format!(
                        "{}: reading back the per-frame errors: {e}",
                        self.sequence
                    ))
                })?;
                for (f, row) in errors.chunks(joints.len()).enumerate() {
                    let upper = mean_of(row, joints.upper().iter().copied());
                    let lower = mean_of(row, joints.lower().iter().copied());
                    let all = mean_of(row, 0..joints.len());
                    file.errors(s.protocol.name(), f as u32 + 1, upper, lower, all)?;
                }
            }
            file.finish()?;
        }
        if let Some(f) = self.figures {
            f.finish(extras);
        }
        Ok(())
    }
}
