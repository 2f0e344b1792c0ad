//! The sitting-versus-standing rule on person-centric poses.
//!
//! A frame is **sitting** when the vertical drop from the pelvis to the ankles (axis 3, "up",
//! in shoulder widths) is less than `ratio` (0.75 by default) times the wearer's leg length in
//! that sequence; otherwise it is **standing**. Pelvis: Kinect `SpineBase`, Panoptic
//! `BodyCenter`; ankles: the mean height of the two ankles; leg length: the median over the
//! sequence's frames of thigh + shin (hip-knee plus knee-ankle, averaged over both legs).
//!
//! Why leg length rather than a percentile of the sequence's own drops: bone lengths do not
//! change with posture, so the reference is right even for a sequence in which the wearer never
//! stands (a seated conversation), where a percentile of its drops would label half of its
//! sitting frames "standing". Standing gives a ratio near 1 (slightly above, since the pelvis
//! joint sits above the hips), sitting on a chair about 0.5 (the shin only), a squat lower
//! still, so 0.75 is far from both. Squats and deep crouches count as sitting.
//! Frames whose leg joints are not finite are left unlabelled.

use you2me_core::skeleton::{kinect, panoptic, JointSet};
use you2me_core::PersonCentricPose;

pub const DEFAULT_SIT_RATIO: f64 = 0.75;

#[derive(Debug, Clone, Copy)]
struct Legs {
    pelvis: usize,
    hips: [usize; 2],
    knees: [usize; 2],
    ankles: [usize; 2],
}

fn legs(set: JointSet) -> Option<Legs> {
    match set {
        JointSet::Kinect25 => Some(Legs {
            pelvis: kinect::SPINE_BASE,
            hips: [kinect::HIP_LEFT, kinect::HIP_RIGHT],
            knees: [kinect::KNEE_LEFT, kinect::KNEE_RIGHT],
            ankles: [kinect::ANKLE_LEFT, kinect::ANKLE_RIGHT],
        }),
        JointSet::Panoptic19 => Some(Legs {
            pelvis: panoptic::BODY_CENTER,
            hips: [panoptic::L_HIP, panoptic::R_HIP],
            knees: [panoptic::L_KNEE, panoptic::R_KNEE],
            ankles: [panoptic::L_ANKLE, panoptic::R_ANKLE],
        }),
        JointSet::Body25 => None,
    }
}

fn d(a: [f64; 3], b: [f64; 3]) -> f64 {
    you2me_core::skeleton::dist(a, b)
}

/// Pelvis height above the mean ankle height (NaN when not computable).
pub fn pelvis_drop(set: JointSet, pose: &PersonCentricPose) -> f64 {
    let Some(l) = legs(set) else { return f64::NAN };
    if pose.len() != set.len() {
        return f64::NAN;
    }
    pose[l.pelvis][2] - (pose[l.ankles[0]][2] + pose[l.ankles[1]][2]) / 2.0
}

/// Thigh + shin, averaged over both legs (NaN when not computable).
pub fn leg_length(set: JointSet, pose: &[[f64; 3]]) -> f64 {
    let Some(l) = legs(set) else { return f64::NAN };
    if pose.len() != set.len() {
        return f64::NAN;
    }
    let side =
        |s: usize| d(pose[l.hips[s]], pose[l.knees[s]]) + d(pose[l.knees[s]], pose[l.ankles[s]]);
    (side(0) + side(1)) / 2.0
}

/// One sequence's labels: `Some(true)` sitting, `Some(false)` standing, `None` unknown; and
/// the leg-length reference used (NaN when no frame had finite legs).
pub fn classify_sequence(
    set: JointSet,
    poses: &[PersonCentricPose],
    ratio: f64,
) -> (Vec<Option<bool>>, f64) {
    let reference = you2me_core::frame::median(poses.iter().map(|p| leg_length(set, p)));
    let labels = poses
        .iter()
        .map(|p| {
            let drop = pelvis_drop(set, p);
            if drop.is_finite() && reference.is_finite() && reference > 0.0 {
                Some(drop < ratio * reference)
            } else {
                None
            }
        })
        .collect();
    (labels, reference)
}

/// The rule as recorded in model cards.
pub fn describe(set: JointSet, ratio: f64) -> serde_json::Value {
    let (pelvis, ankles) = match set {
        JointSet::Panoptic19 => ("BodyCenter", "lAnkle/rAnkle"),
        _ => ("SpineBase", "AnkleLeft/AnkleRight"),
    };
    serde_json::json!({
        "rule": format!(
            "sitting when (pelvis up - mean ankle up) < {ratio} x sequence median of (thigh + shin); \
             up = person-centric axis 3, units = shoulder widths; squats count as sitting"
        ),
        "ratio": ratio,
        "pelvis_joint": pelvis,
        "ankle_joints": ankles,
    })
}
