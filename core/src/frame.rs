//! The paper's person-centric frame (Sec. 3.1), made precise.
//!
//! * Origin: the wearer's chest camera. No joint marks the camera, so a stand-in is used:
//!   Kinect `SpineMid`, Panoptic the midpoint of `Neck` and `BodyCenter` (the same point the
//!   scoring protocols centre on, so a person-centric pose and a scored pose share an origin).
//! * Axis 3 (up): the capture's up direction, +y for Kinect, -y for Panoptic.
//! * Axis 2 (left): the shoulder line `ShoulderLeft - ShoulderRight` projected onto the
//!   horizontal plane, normalised.
//! * Axis 1 (forward): axis 2 x axis 3, the horizontal direction the chest faces. The three
//!   axes are right-handed, so the change of frame is a proper rotation.
//! * Scale: the wearer's 3D shoulder width in that frame is 1 (units of shoulder widths).
//!
//! Everything is computed per frame, from the wearer's own released skeleton.

use crate::error::{CoreError, Result};
use crate::pose::{PersonCentricPose, ReleasedPose};
use crate::sequence::Capture;
use crate::skeleton::{kinect, panoptic, shoulder_width};
use serde::{Deserialize, Serialize};

/// The shoulder width, in cm, that every centimetre error is reported at: both protocols
/// rescale poses to it (the original script's `30 / width`), and a person-centric unit (one
/// shoulder width) is this many cm.
pub const REFERENCE_SHOULDER_CM: f64 = 30.0;

/// A similarity transform from released coordinates to the person-centric frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BodyFrame {
    /// The chest stand-in, in released coordinates.
    pub origin: [f64; 3],
    /// Rows: axis 1 (forward), axis 2 (left), axis 3 (up), as unit vectors in released coordinates.
    pub axes: [[f64; 3]; 3],
    /// Shoulder width in released units; person-centric coordinates are divided by it.
    pub scale: f64,
}

/// The chest stand-in of a pose (see the module docs).
pub fn chest_origin(capture: Capture, pose: &[[f64; 3]]) -> [f64; 3] {
    match capture {
        Capture::Kinect => pose[kinect::SPINE_MID],
        Capture::Panoptic => {
            let a = pose[panoptic::NECK];
            let b = pose[panoptic::BODY_CENTER];
            [
                (a[0] + b[0]) / 2.0,
                (a[1] + b[1]) / 2.0,
                (a[2] + b[2]) / 2.0,
            ]
        }
    }
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl BodyFrame {
    /// The person-centric frame of one released wearer pose.
    pub fn of_pose(capture: Capture, pose: &ReleasedPose) -> Result<BodyFrame> {
        let set = capture.joint_set();
        if pose.len() != set.len() {
            return Err(CoreError::Geometry(format!(
                "pose has {} joints, {} expects {}",
                pose.len(),
                capture,
                set.len()
            )));
        }
        let (l, r) = set.shoulders();
        let up = [0.0, capture.up_sign(), 0.0];
        let s = [
            pose[l][0] - pose[r][0],
            pose[l][1] - pose[r][1],
            pose[l][2] - pose[r][2],
        ];
        // remove the vertical component
        let v = dot(s, up);
        let h = [s[0] - v * up[0], s[1] - v * up[1], s[2] - v * up[2]];
        let hn = dot(h, h).sqrt();
        let scale = shoulder_width(set, pose);
        if !hn.is_finite() || !scale.is_finite() || hn < 1e-9 * scale.max(1e-300) || scale <= 0.0 {
            return Err(CoreError::Geometry(
                "shoulder line is missing, vertical or degenerate; no person-centric frame".into(),
            ));
        }
        let left = [h[0] / hn, h[1] / hn, h[2] / hn];
        let forward = cross(left, up);
        Ok(BodyFrame {
            origin: chest_origin(capture, pose),
            axes: [forward, left, up],
            scale,
        })
    }

    /// Released coordinates -> person-centric coordinates.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let d = [
            p[0] - self.origin[0],
            p[1] - self.origin[1],
            p[2] - self.origin[2],
        ];
        [
            dot(self.axes[0], d) / self.scale,
            dot(self.axes[1], d) / self.scale,
            dot(self.axes[2], d) / self.scale,
        ]
    }

    /// Person-centric coordinates -> released coordinates.
    pub fn invert(&self, q: [f64; 3]) -> [f64; 3] {
        let mut p = self.origin;
        for (k, axis) in self.axes.iter().enumerate() {
            for c in 0..3 {
                p[c] += axis[c] * q[k] * self.scale;
            }
        }
        p
    }

    pub fn apply_pose(&self, pose: &ReleasedPose) -> PersonCentricPose {
        PersonCentricPose::new(pose.iter().map(|&p| self.apply(p)).collect())
    }

    pub fn invert_pose(&self, pose: &PersonCentricPose) -> ReleasedPose {
        ReleasedPose::new(pose.iter().map(|&p| self.invert(p)).collect())
    }
}

/// Convert one released wearer pose to the person-centric frame.
pub fn to_person_centric(
    capture: Capture,
    pose: &ReleasedPose,
) -> Result<(PersonCentricPose, BodyFrame)> {
    let frame = BodyFrame::of_pose(capture, pose)?;
    Ok((frame.apply_pose(pose), frame))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::{shoulder_width, JointSet};

    /// A T-ish Kinect pose facing -z (toward a Kinect sensor), y up, left at -x.
    fn kinect_pose() -> ReleasedPose {
        let mut p = ReleasedPose::new(vec![[0.0; 3]; 25]);
        p[kinect::SPINE_BASE] = [0.5, 0.5, 0.5];
        p[kinect::SPINE_MID] = [0.5, 0.6, 0.5];
        p[kinect::SPINE_SHOULDER] = [0.5, 0.7, 0.5];
        p[kinect::NECK] = [0.5, 0.72, 0.5];
        p[kinect::HEAD] = [0.5, 0.75, 0.5];
        p[kinect::SHOULDER_LEFT] = [0.45, 0.7, 0.5];
        p[kinect::SHOULDER_RIGHT] = [0.55, 0.7, 0.5];
        p[kinect::FOOT_LEFT] = [0.47, 0.25, 0.45];
        p[kinect::FOOT_RIGHT] = [0.53, 0.25, 0.45];
        p[kinect::ANKLE_LEFT] = [0.47, 0.26, 0.5];
        p[kinect::ANKLE_RIGHT] = [0.53, 0.26, 0.5];
        p
    }

    #[test]
    fn kinect_frame_is_upright_faces_axis1_and_has_unit_shoulders() {
        let pose = kinect_pose();
        let (pc, frame) = to_person_centric(Capture::Kinect, &pose).unwrap();
        assert!((shoulder_width(JointSet::Kinect25, &pc) - 1.0).abs() < 1e-12);
        assert!(pc[kinect::SPINE_MID].iter().all(|v| v.abs() < 1e-12));
        assert!(pc[kinect::HEAD][2] > 1.0, "head is up");
        assert!(
            pc[kinect::SHOULDER_LEFT][1] > 0.4,
            "left shoulder on +axis2"
        );
        assert!(
            pc[kinect::FOOT_LEFT][0] > pc[kinect::ANKLE_LEFT][0],
            "feet point forward"
        );
        let back = frame.invert_pose(&pc);
        for (a, b) in back.iter().zip(&pose) {
            for c in 0..3 {
                assert!((a[c] - b[c]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn panoptic_y_down_is_handled() {
        // The Kinect pose expressed in a y-down, cm frame: (x, y, z) -> (100x, -100y, -100z)
        // keeps the frame right-handed (a rotation by pi about x).
        let k = kinect_pose();
        let mut p = ReleasedPose::new(vec![[0.0; 3]; 19]);
        let map = [
            (panoptic::NECK, kinect::NECK),
            (panoptic::BODY_CENTER, kinect::SPINE_BASE),
            (panoptic::L_SHOULDER, kinect::SHOULDER_LEFT),
            (panoptic::R_SHOULDER, kinect::SHOULDER_RIGHT),
            (panoptic::NOSE, kinect::HEAD),
            (panoptic::L_ANKLE, kinect::ANKLE_LEFT),
        ];
        for (pi, ki) in map {
            let q = k[ki];
            p[pi] = [100.0 * q[0], -100.0 * q[1], -100.0 * q[2]];
        }
        let (pc, _) = to_person_centric(Capture::Panoptic, &p).unwrap();
        assert!((shoulder_width(JointSet::Panoptic19, &pc) - 1.0).abs() < 1e-12);
        assert!(pc[panoptic::NOSE][2] > 0.5, "nose is up");
        assert!(pc[panoptic::L_SHOULDER][1] > 0.4);
    }

    #[test]
    fn degenerate_shoulders_are_an_error() {
        let mut pose = kinect_pose();
        pose[kinect::SHOULDER_LEFT] = pose[kinect::SHOULDER_RIGHT];
        assert!(BodyFrame::of_pose(Capture::Kinect, &pose).is_err());
        pose[kinect::SHOULDER_LEFT] = [f64::NAN; 3];
        assert!(BodyFrame::of_pose(Capture::Kinect, &pose).is_err());
    }
}

/// A person-centric pose expressed in the capture's released convention, so that it can be
/// scored exactly like an external prediction:
/// * Kinect: `(x, y, z) = s * (-forward, up, left)`, the frame of the official `trans_pose`
///   (y up, shoulders along z with the left one at +z, hands toward -x);
/// * Panoptic: `(x, y, z) = s * (forward, -up, left)` (y down, as released).
///
/// Both maps are proper rotations (no mirror), and `s` is the wearer's shoulder width in
/// released units (0.1 for Kinect, centimetres for Panoptic).
pub fn person_centric_to_released(
    capture: Capture,
    pose: &PersonCentricPose,
    s: f64,
) -> ReleasedPose {
    ReleasedPose::new(
        pose.iter()
            .map(|q| match capture {
                Capture::Kinect => [-q[0] * s, q[2] * s, q[1] * s],
                Capture::Panoptic => [q[0] * s, -q[2] * s, q[1] * s],
            })
            .collect(),
    )
}

/// Median of the finite values (`NaN` when there are none).
pub fn median(values: impl IntoIterator<Item = f64>) -> f64 {
    let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

#[cfg(test)]
mod convention_tests {
    use super::*;

    #[test]
    fn released_convention_round_trips_through_the_frame() {
        for capture in [Capture::Kinect, Capture::Panoptic] {
            let set = capture.joint_set();
            let (l, r) = set.shoulders();
            let mut pc = vec![[0.0, 0.0, 0.0]; set.len()];
            pc[l] = [0.0, 0.5, 0.1];
            pc[r] = [0.0, -0.5, 0.1];
            for (j, p) in pc.iter_mut().enumerate() {
                if j != l && j != r {
                    *p = [
                        0.1 * j as f64,
                        0.05 * (j % 3) as f64,
                        -0.2 * j as f64 / 10.0,
                    ];
                }
            }
            // keep the chest origin where it was
            let pc = PersonCentricPose::new(pc);
            let rel = person_centric_to_released(capture, &pc, 7.0);
            let (back, _) = to_person_centric(capture, &rel).unwrap();
            let origin = chest_origin(capture, &pc);
            for (a, b) in back.iter().zip(&pc) {
                for c in 0..3 {
                    assert!(
                        (a[c] - (b[c] - origin[c])).abs() < 1e-9,
                        "{capture}: {a:?} vs {b:?}"
                    );
                }
            }
        }
    }
}
