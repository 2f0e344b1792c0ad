//! The pose a missing prediction is scored as under the `clean` protocol: the mean
//! person-centric wearer pose of the training split. A method that abstains on a frame is
//! charged what knowing nothing but the training set gives, so abstaining cannot help.

use you2me_core::frame::to_person_centric;
use you2me_core::{Capture, PersonCentricPose, ReleasedPose};

/// Per-joint mean of person-centric wearer poses, built from released poses frame by frame.
/// A joint counts in a frame where it is a finite number (and its confidence >= 0, where the
/// capture has one) and the frame has a person-centric frame.
#[derive(Debug, Clone)]
pub struct FallbackPose {
    capture: Capture,
    sum: Vec<[f64; 3]>,
    count: Vec<u64>,
}

impl FallbackPose {
    pub fn new(capture: Capture) -> FallbackPose {
        let j = capture.joint_set().len();
        FallbackPose {
            capture,
            sum: vec![[0.0; 3]; j],
            count: vec![0; j],
        }
    }

    /// Add one released wearer pose of the training split.
    pub fn push_released(&mut self, pose: &ReleasedPose, confidence: Option<&[f64]>) {
        let Ok((pc, _)) = to_person_centric(self.capture, pose) else {
            return;
        };
        for (k, p) in pc.iter().enumerate() {
            let confident = confidence.is_none_or(|c| c.get(k).is_some_and(|&v| v >= 0.0));
            if confident && p.iter().all(|v| v.is_finite()) {
                for (sum, v) in self.sum[k].iter_mut().zip(p) {
                    *sum += v;
                }
                self.count[k] += 1;
            }
        }
    }

    /// The mean pose; `None` when no frame was added. A joint never seen is NaN (it is then
    /// left out of the scores, as an invalid joint is).
    pub fn finish(self) -> Option<PersonCentricPose> {
        if self.count.iter().all(|&n| n == 0) {
            return None;
        }
        Some(PersonCentricPose::new(
            self.sum
                .iter()
                .zip(&self.count)
                .map(|(s, &n)| {
                    if n == 0 {
                        [f64::NAN; 3]
                    } else {
                        s.map(|v| v / n as f64)
                    }
                })
                .collect(),
        ))
    }
}
