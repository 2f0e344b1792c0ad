//! The ground truth of a block of frames, as scoring and the figures need it.

use you2me_core::format::SequenceData;
use you2me_core::{PersonCentricPose, ReleasedPose};

/// What scoring and the figures need of a block of frames: the wearer's poses and how much of
/// the interactee OpenPose saw. A block waits in this form while a stepper that looks ahead
/// has not answered it, without the method's inputs (homographies, keypoints, scene).
pub(crate) struct Truth {
    pub first_frame: usize,
    pub wearer_released: Vec<ReleasedPose>,
    pub wearer_confidence: Option<Vec<Vec<f64>>>,
    pub wearer_pc: Vec<PersonCentricPose>,
    /// The share of the interactee's keypoints detected, per frame.
    pub visible: Vec<f64>,
}

impl Truth {
    /// The block's truth; the figures' inputs (person-centric poses, visibility) only when
    /// `figures` are drawn for this sequence, the person-centric poses also when `keep_pc`
    /// (a predictions file draws them).
    pub fn of(block: SequenceData, figures: bool, keep_pc: bool) -> Truth {
        Truth {
            first_frame: block.first_frame,
            visible: if figures {
                block
                    .keypoints
                    .iter()
                    .map(|k| k.visible_fraction())
                    .collect()
            } else {
                Vec::new()
            },
            wearer_released: block.wearer_released,
            wearer_confidence: block.wearer_confidence,
            wearer_pc: if figures || keep_pc {
                block.wearer_pc
            } else {
                Vec::new()
            },
        }
    }

    pub fn frames(&self) -> usize {
        self.wearer_released.len()
    }

    /// The first `n` frames as a block of their own; `self` keeps the rest.
    pub(crate) fn split_front(&mut self, n: usize) -> Truth {
        let n = n.min(self.frames());
        let rest = Truth {
            first_frame: self.first_frame + n,
            wearer_released: self.wearer_released.split_off(n),
            wearer_confidence: self
                .wearer_confidence
                .as_mut()
                .map(|c| c.split_off(n.min(c.len()))),
            wearer_pc: self.wearer_pc.split_off(n.min(self.wearer_pc.len())),
            visible: self.visible.split_off(n.min(self.visible.len())),
        };
        std::mem::replace(self, rest)
    }
}
