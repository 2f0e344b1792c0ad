//! A method's poses in the coordinates they were given in, tagged so that a pose is never
//! scored as if it were in the other frame.

use crate::PredictionFrame;
use you2me_core::{PersonCentricPose, ReleasedPose};

/// The predicted poses of consecutive frames, in one of the two frames a prediction may be
/// given in ([`PredictionFrame`]).
#[derive(Debug, Clone, PartialEq)]
pub enum PredictedPoses {
    /// In the capture's released convention.
    Capture(Vec<ReleasedPose>),
    /// In the ground-truth wearer's person-centric frame (what every method here predicts).
    PersonCentric(Vec<PersonCentricPose>),
}

/// One frame of [`PredictedPoses`].
#[derive(Debug, Clone, Copy)]
pub enum PredictedPose<'a> {
    Capture(&'a ReleasedPose),
    PersonCentric(&'a PersonCentricPose),
}

impl PredictedPoses {
    /// Points read from a file or a caller, declared to be in `frame`'s coordinates.
    pub fn from_points(frame: PredictionFrame, poses: Vec<Vec<[f64; 3]>>) -> Self {
        match frame {
            PredictionFrame::Capture => {
                PredictedPoses::Capture(poses.into_iter().map(ReleasedPose::new).collect())
            }
            PredictionFrame::PersonCentric => PredictedPoses::PersonCentric(
                poses.into_iter().map(PersonCentricPose::new).collect(),
            ),
        }
    }

    /// The bare points, dropping the frame.
    pub fn into_points(self) -> Vec<Vec<[f64; 3]>> {
        match self {
            PredictedPoses::Capture(v) => v.into_iter().map(ReleasedPose::into_points).collect(),
            PredictedPoses::PersonCentric(v) => {
                v.into_iter().map(PersonCentricPose::into_points).collect()
            }
        }
    }

    pub fn frame(&self) -> PredictionFrame {
        match self {
            PredictedPoses::Capture(_) => PredictionFrame::Capture,
            PredictedPoses::PersonCentric(_) => PredictionFrame::PersonCentric,
        }
    }

    pub fn len(&self) -> usize {
        match self {
            PredictedPoses::Capture(v) => v.len(),
            PredictedPoses::PersonCentric(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Frame `f` (0-based); panics past the end, as indexing does.
    pub fn get(&self, f: usize) -> PredictedPose<'_> {
        match self {
            PredictedPoses::Capture(v) => PredictedPose::Capture(&v[f]),
            PredictedPoses::PersonCentric(v) => PredictedPose::PersonCentric(&v[f]),
        }
    }

    /// Frames `start..end` as a block of their own.
    pub fn slice(&self, start: usize, end: usize) -> PredictedPoses {
        match self {
            PredictedPoses::Capture(v) => PredictedPoses::Capture(v[start..end].to_vec()),
            PredictedPoses::PersonCentric(v) => {
                PredictedPoses::PersonCentric(v[start..end].to_vec())
            }
        }
    }
}

impl PredictedPose<'_> {
    /// The points, whatever their frame (for checks that do not depend on it: counts,
    /// finiteness).
    pub fn points(&self) -> &[[f64; 3]] {
        match self {
            PredictedPose::Capture(p) => p.points(),
            PredictedPose::PersonCentric(p) => p.points(),
        }
    }
}
