//! What a protocol computes for one sequence, before grouping.

use crate::prediction::PredictedPoses;
use you2me_core::ReleasedPose;

/// One validated (ground truth, prediction) pair: same frame count (>= 1), every pose with the
/// capture's joint count, confidence (if any) with one value per joint and frame.
pub(crate) struct PairInput<'a> {
    pub gt: &'a [ReleasedPose],
    pub confidence: Option<&'a [Vec<f64>]>,
    pub pred: &'a PredictedPoses,
}

/// A protocol's numbers for one sequence, in cm. NaN means "no value" (`clean`) or a value
/// poisoned by NaN input (`you2me`, as in the original script).
#[derive(Debug, Clone)]
pub(crate) struct SequenceScore {
    /// Frames scored: the group weight.
    pub frames: u64,
    /// Frames of `frames` the method predicted (every joint a finite number); the rest were
    /// scored as the fallback pose (`clean`) or poisoned the totals (`you2me`).
    pub predicted: u64,
    pub excluded: u64,
    pub upper: f64,
    pub lower: f64,
    pub all: f64,
    pub mpjpe: f64,
    pub pa_mpjpe: f64,
    pub accel: f64,
    /// Per joint, in the joint set's order.
    pub per_joint: Vec<f64>,
    /// Weight of each per-joint value when groups are formed (0 = no value).
    pub per_joint_weight: Vec<f64>,
}

impl SequenceScore {
    /// The group metrics in a fixed order: upper, lower, all, mpjpe, pa_mpjpe, accel.
    pub(crate) fn values(&self) -> [f64; 6] {
        [
            self.upper,
            self.lower,
            self.all,
            self.mpjpe,
            self.pa_mpjpe,
            self.accel,
        ]
    }
}
