//! Joint sets: Kinect v2 (25), CMU Panoptic `joints19` (19) and OpenPose BODY_25 (25).
//!
//! Orders, names and the upper/lower split follow `reference/dataset-formats.md` §2 and
//! `official-protocol.md`. Indices in this crate are always 0-based; the original MATLAB
//! script's 1-based numbers appear only in comments.

use serde::{Deserialize, Serialize};

/// One pose: a position per joint, in the order of its [`JointSet`].
pub type Pose = Vec<[f64; 3]>;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JointSet {
    Kinect25,
    Panoptic19,
    Body25,
}

pub const KINECT_NAMES: [&str; 25] = [
    "SpineBase",
    "SpineMid",
    "Neck",
    "Head",
    "ShoulderLeft",
    "ElbowLeft",
    "WristLeft",
    "HandLeft",
    "ShoulderRight",
    "ElbowRight",
    "WristRight",
    "HandRight",
    "HipLeft",
    "KneeLeft",
    "AnkleLeft",
    "FootLeft",
    "HipRight",
    "KneeRight",
    "AnkleRight",
    "FootRight",
    "SpineShoulder",
    "HandTipLeft",
    "ThumbLeft",
    "HandTipRight",
    "ThumbRight",
];

pub const PANOPTIC_NAMES: [&str; 19] = [
    "Neck",
    "Nose",
    "BodyCenter",
    "lShoulder",
    "lElbow",
    "lWrist",
    "lHip",
    "lKnee",
    "lAnkle",
    "rShoulder",
    "rElbow",
    "rWrist",
    "rHip",
    "rKnee",
    "rAnkle",
    "lEye",
    "lEar",
    "rEye",
    "rEar",
];

pub const BODY25_NAMES: [&str; 25] = [
    "Nose",
    "Neck",
    "RShoulder",
    "RElbow",
    "RWrist",
    "LShoulder",
    "LElbow",
    "LWrist",
    "MidHip",
    "RHip",
    "RKnee",
    "RAnkle",
    "LHip",
    "LKnee",
    "LAnkle",
    "REye",
    "LEye",
    "REar",
    "LEar",
    "LBigToe",
    "LSmallToe",
    "LHeel",
    "RBigToe",
    "RSmallToe",
    "RHeel",
];

/// Kinect v2 joint indices used by name elsewhere.
pub mod kinect {
    pub const SPINE_BASE: usize = 0;
    pub const SPINE_MID: usize = 1;
    pub const NECK: usize = 2;
    pub const HEAD: usize = 3;
    pub const SHOULDER_LEFT: usize = 4;
    pub const ELBOW_LEFT: usize = 5;
    pub const WRIST_LEFT: usize = 6;
    pub const HAND_LEFT: usize = 7;
    pub const SHOULDER_RIGHT: usize = 8;
    pub const ELBOW_RIGHT: usize = 9;
    pub const WRIST_RIGHT: usize = 10;
    pub const HAND_RIGHT: usize = 11;
    pub const HIP_LEFT: usize = 12;
    pub const KNEE_LEFT: usize = 13;
    pub const ANKLE_LEFT: usize = 14;
    pub const FOOT_LEFT: usize = 15;
    pub const HIP_RIGHT: usize = 16;
    pub const KNEE_RIGHT: usize = 17;
    pub const ANKLE_RIGHT: usize = 18;
    pub const FOOT_RIGHT: usize = 19;
    pub const SPINE_SHOULDER: usize = 20;
    pub const HAND_TIP_LEFT: usize = 21;
    pub const THUMB_LEFT: usize = 22;
    pub const HAND_TIP_RIGHT: usize = 23;
    pub const THUMB_RIGHT: usize = 24;
    /// The official upper set (MATLAB 2..12, 21..25): 16 joints, SpineMid included.
    pub const UPPER: [usize; 16] = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 20, 21, 22, 23, 24];
    /// The official lower set (MATLAB 1, 13..20): 9 joints.
    pub const LOWER: [usize; 9] = [0, 12, 13, 14, 15, 16, 17, 18, 19];
}

/// Panoptic `joints19` indices used by name elsewhere.
pub mod panoptic {
    pub const NECK: usize = 0;
    pub const NOSE: usize = 1;
    pub const BODY_CENTER: usize = 2;
    pub const L_SHOULDER: usize = 3;
    pub const L_ELBOW: usize = 4;
    pub const L_WRIST: usize = 5;
    pub const L_HIP: usize = 6;
    pub const L_KNEE: usize = 7;
    pub const L_ANKLE: usize = 8;
    pub const R_SHOULDER: usize = 9;
    pub const R_ELBOW: usize = 10;
    pub const R_WRIST: usize = 11;
    pub const R_HIP: usize = 12;
    pub const R_KNEE: usize = 13;
    pub const R_ANKLE: usize = 14;
    pub const L_EYE: usize = 15;
    pub const L_EAR: usize = 16;
    pub const R_EYE: usize = 17;
    pub const R_EAR: usize = 18;
    /// mmpose's keypoint types (dataset-formats §4.3): 12 upper joints.
    pub const UPPER: [usize; 12] = [0, 1, 3, 4, 5, 9, 10, 11, 15, 16, 17, 18];
    /// 7 lower joints.
    pub const LOWER: [usize; 7] = [2, 6, 7, 8, 12, 13, 14];
}

/// OpenPose BODY_25 indices used by name elsewhere.
pub mod body25 {
    pub const NOSE: usize = 0;
    pub const NECK: usize = 1;
    pub const R_SHOULDER: usize = 2;
    pub const L_SHOULDER: usize = 5;
    pub const MID_HIP: usize = 8;
}

const KINECT_BONES: [(usize, usize); 24] = [
    (0, 1),
    (1, 20),
    (20, 2),
    (2, 3),
    (20, 4),
    (4, 5),
    (5, 6),
    (6, 7),
    (7, 21),
    (6, 22),
    (20, 8),
    (8, 9),
    (9, 10),
    (10, 11),
    (11, 23),
    (10, 24),
    (0, 12),
    (12, 13),
    (13, 14),
    (14, 15),
    (0, 16),
    (16, 17),
    (17, 18),
    (18, 19),
];

const PANOPTIC_BONES: [(usize, usize); 18] = [
    (0, 1),
    (0, 2),
    (0, 3),
    (3, 4),
    (4, 5),
    (0, 9),
    (9, 10),
    (10, 11),
    (2, 6),
    (6, 7),
    (7, 8),
    (2, 12),
    (12, 13),
    (13, 14),
    (1, 15),
    (15, 16),
    (1, 17),
    (17, 18),
];

const BODY25_BONES: [(usize, usize); 24] = [
    (0, 1),
    (1, 2),
    (2, 3),
    (3, 4),
    (1, 5),
    (5, 6),
    (6, 7),
    (1, 8),
    (8, 9),
    (9, 10),
    (10, 11),
    (8, 12),
    (12, 13),
    (13, 14),
    (0, 15),
    (15, 17),
    (0, 16),
    (16, 18),
    (14, 19),
    (19, 20),
    (14, 21),
    (11, 22),
    (22, 23),
    (11, 24),
];

/// Panoptic joints19 -> BODY_25 keypoint (for projecting a 3D body to OpenPose-like 2D);
/// from dataset-formats §2.4: BODY_25 0..18 take these Panoptic joints.
pub const PANOPTIC_TO_BODY25: [usize; 19] = [
    1, 0, 9, 10, 11, 3, 4, 5, 2, 12, 13, 14, 6, 7, 8, 17, 15, 18, 16,
];

impl JointSet {
    pub fn len(self) -> usize {
        self.names().len()
    }
    pub fn is_empty(self) -> bool {
        false
    }
    pub fn names(self) -> &'static [&'static str] {
        match self {
            JointSet::Kinect25 => &KINECT_NAMES,
            JointSet::Panoptic19 => &PANOPTIC_NAMES,
            JointSet::Body25 => &BODY25_NAMES,
        }
    }
    pub fn bones(self) -> &'static [(usize, usize)] {
        match self {
            JointSet::Kinect25 => &KINECT_BONES,
            JointSet::Panoptic19 => &PANOPTIC_BONES,
            JointSet::Body25 => &BODY25_BONES,
        }
    }
    /// Upper-body joints (the official Kinect set includes SpineMid; see `official-protocol.md`).
    pub fn upper(self) -> &'static [usize] {
        match self {
            JointSet::Kinect25 => &kinect::UPPER,
            JointSet::Panoptic19 => &panoptic::UPPER,
            JointSet::Body25 => &[0, 1, 2, 3, 4, 5, 6, 7, 15, 16, 17, 18],
        }
    }
    pub fn lower(self) -> &'static [usize] {
        match self {
            JointSet::Kinect25 => &kinect::LOWER,
            JointSet::Panoptic19 => &panoptic::LOWER,
            JointSet::Body25 => &[8, 9, 10, 11, 12, 13, 14, 19, 20, 21, 22, 23, 24],
        }
    }
    pub fn is_upper(self, joint: usize) -> bool {
        self.upper().contains(&joint)
    }
    /// (left, right) shoulder indices.
    pub fn shoulders(self) -> (usize, usize) {
        match self {
            JointSet::Kinect25 => (kinect::SHOULDER_LEFT, kinect::SHOULDER_RIGHT),
            JointSet::Panoptic19 => (panoptic::L_SHOULDER, panoptic::R_SHOULDER),
            JointSet::Body25 => (body25::L_SHOULDER, body25::R_SHOULDER),
        }
    }
    pub fn index_of(self, name: &str) -> Option<usize> {
        self.names().iter().position(|n| *n == name)
    }
}

/// Euclidean distance of two points.
pub fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Shoulder width of a pose.
pub fn shoulder_width(set: JointSet, pose: &[[f64; 3]]) -> f64 {
    let (l, r) = set.shoulders();
    dist(pose[l], pose[r])
}

/// The release's normalisation of Kinect v2 camera-space joints (metres): scaled to a
/// shoulder width of exactly 0.1 and translated so that SpineBase sits at (0.5, 0.5, 0.5).
/// Axes are kept. A degenerate shoulder line (width below 1e-9) keeps the scale.
pub fn kinect_release_normalise(raw: &[[f64; 3]]) -> Pose {
    let sw = shoulder_width(JointSet::Kinect25, raw);
    let s = if sw > 1e-9 { 0.1 / sw } else { 1.0 };
    let base = raw[kinect::SPINE_BASE];
    raw.iter()
        .map(|p| {
            [
                (p[0] - base[0]) * s + 0.5,
                (p[1] - base[1]) * s + 0.5,
                (p[2] - base[2]) * s + 0.5,
            ]
        })
        .collect()
}

/// Flatten a pose to `3J` numbers (x, y, z per joint).
pub fn flatten(pose: &[[f64; 3]]) -> Vec<f64> {
    pose.iter().flat_map(|p| p.iter().copied()).collect()
}

/// Inverse of [`flatten`]; `None` when the count is not a multiple of 3.
pub fn unflatten(values: &[f64]) -> Option<Pose> {
    if !values.len().is_multiple_of(3) {
        return None;
    }
    Some(values.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sets_have_documented_sizes_and_partition() {
        assert_eq!(JointSet::Kinect25.len(), 25);
        assert_eq!(JointSet::Panoptic19.len(), 19);
        assert_eq!(JointSet::Body25.len(), 25);
        for set in [JointSet::Kinect25, JointSet::Panoptic19] {
            let mut all: Vec<usize> = set.upper().iter().chain(set.lower()).copied().collect();
            all.sort();
            assert_eq!(
                all,
                (0..set.len()).collect::<Vec<_>>(),
                "{set:?} upper+lower is a partition"
            );
            // bones form a tree over all joints
            assert_eq!(set.bones().len(), set.len() - 1);
        }
        assert_eq!(JointSet::Kinect25.index_of("HandTipRight"), Some(23));
        assert_eq!(JointSet::Panoptic19.index_of("rShoulder"), Some(9));
    }
}
