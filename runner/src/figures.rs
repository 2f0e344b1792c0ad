//! The report's figure data of one test sequence, gathered block by block.

use crate::truth::Truth;
use you2me_core::format::SequenceMeta;
use you2me_core::frame::REFERENCE_SHOULDER_CM;
use you2me_core::skeleton::dist;
use you2me_core::{Capture, PersonCentricPose};

/// Per-frame person-centric error (cm at the reference shoulder width) and best/worst
/// snapshots of one test sequence.
pub(crate) struct FigureData {
    capture: Capture,
    sequence: String,
    method: String,
    err: Vec<f64>,
    visible: Vec<f64>,
    /// (frame index, error, truth, prediction) of the first lowest and the last highest error.
    best: Option<(usize, f64, PersonCentricPose, PersonCentricPose)>,
    worst: Option<(usize, f64, PersonCentricPose, PersonCentricPose)>,
}

impl FigureData {
    pub fn new(meta: &SequenceMeta, method: &str) -> Self {
        FigureData {
            capture: meta.capture,
            sequence: meta.sequence.clone(),
            method: method.to_string(),
            err: Vec::new(),
            visible: Vec::new(),
            best: None,
            worst: None,
        }
    }

    pub fn push(&mut self, block: &Truth, pc: &[PersonCentricPose]) {
        for (i, (t, p)) in block.wearer_pc.iter().zip(pc).enumerate() {
            let d: Vec<f64> = t
                .iter()
                .zip(p)
                .map(|(a, b)| dist(*a, *b) * REFERENCE_SHOULDER_CM)
                .filter(|v| v.is_finite())
                .collect();
            let e = if d.is_empty() {
                f64::NAN
            } else {
                d.iter().sum::<f64>() / d.len() as f64
            };
            let f = block.first_frame + i;
            if e.is_finite() {
                if self.best.as_ref().is_none_or(|b| e < b.1) {
                    self.best = Some((f, e, t.clone(), p.clone()));
                }
                if self.worst.as_ref().is_none_or(|w| e >= w.1) {
                    self.worst = Some((f, e, t.clone(), p.clone()));
                }
            }
            self.err.push(e);
        }
        self.visible.extend(&block.visible);
    }

    pub fn finish(self, extras: &mut you2me_reports::Extras) {
        for (label, pick) in [("best", self.best), ("worst", self.worst)] {
            if let Some((f, _, truth, pred)) = pick {
                extras.snapshots.push(you2me_reports::Snapshot {
                    capture: self.capture,
                    sequence: self.sequence.clone(),
                    frame: f as u32 + 1,
                    joint_set: self.capture.joint_set(),
                    truth: truth.into_points(),
                    predictions: vec![(self.method.clone(), pred.into_points())],
                    label: format!("{label} frame of {}", self.method),
                });
            }
        }
        extras.series.push(you2me_reports::SeriesData {
            capture: self.capture,
            sequence: self.sequence,
            per_method_error_cm: vec![(self.method, self.err)],
            interactee_visible: self.visible,
        });
    }
}
