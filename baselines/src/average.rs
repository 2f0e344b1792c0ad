//! `stand` and `sit`: one constant pose for every frame, the mean person-centric pose over
//! the standing (or sitting) training frames of the capture (You2Me paper, Sec. 4).

use crate::error::MethodError;
use crate::posture::{classify_sequence, describe, DEFAULT_SIT_RATIO};
use crate::{finite_pose, CapturePart};
use serde::{Deserialize, Serialize};
use std::path::Path;
use you2me_core::format::SequenceData;
use you2me_core::{Capture, JointSet, MethodId, PersonCentricPose, Pose};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Posture {
    Stand,
    Sit,
}

impl Posture {
    pub fn method(self) -> &'static str {
        match self {
            Posture::Stand => MethodId::Stand.name(),
            Posture::Sit => MethodId::Sit.name(),
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AverageConfig {
    /// Sitting when the pelvis-to-ankle drop is below this fraction of the leg length.
    pub sit_ratio: f64,
}

impl Default for AverageConfig {
    fn default() -> Self {
        AverageConfig {
            sit_ratio: DEFAULT_SIT_RATIO,
        }
    }
}

impl AverageConfig {
    pub fn validate(&self, method: &str) -> Result<(), MethodError> {
        if !(self.sit_ratio.is_finite() && self.sit_ratio > 0.0) {
            return Err(MethodError::config(
                method,
                format!(
                    "sit_ratio must be a positive number, got {}",
                    self.sit_ratio
                ),
            ));
        }
        Ok(())
    }
}

/// The saved form of one capture's average pose (`<capture>.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct AverageArtifact {
    pub format: u32,
    pub method: String,
    pub capture: Capture,
    pub joint_set: JointSet,
    pub pose: Pose,
}

pub struct AveragePart {
    pub pose: PersonCentricPose,
}

impl CapturePart for AveragePart {
    fn predict(&self, seq: &SequenceData) -> Result<Vec<PersonCentricPose>, MethodError> {
        Ok(vec![self.pose.clone(); seq.frames()])
    }
    fn framewise(&self) -> bool {
        true
    }
}

/// Train on one capture's sequences; returns the part, its artifact and the card parameters.
pub fn train(
    posture: Posture,
    capture: Capture,
    seqs: &[&SequenceData],
    cfg: &AverageConfig,
) -> Result<(AveragePart, AverageArtifact, serde_json::Value), MethodError> {
    let method = posture.method();
    let set = capture.joint_set();
    let j = set.len();
    let mut sum = vec![[0.0f64; 3]; j];
    let (mut used, mut other, mut skipped) = (0usize, 0usize, 0usize);
    for seq in seqs {
        let (labels, _) = classify_sequence(set, &seq.wearer_pc, cfg.sit_ratio);
        for (pose, label) in seq.wearer_pc.iter().zip(labels) {
            if !finite_pose(pose, j) {
                skipped += 1;
                continue;
            }
            let Some(sitting) = label else {
                skipped += 1;
                continue;
            };
            if sitting == (posture == Posture::Sit) {
                used += 1;
                for (s, p) in sum.iter_mut().zip(pose) {
                    for c in 0..3 {
                        s[c] += p[c];
                    }
                }
            } else {
                other += 1;
            }
        }
    }
    if used == 0 {
        let which = match posture {
            Posture::Stand => "standing",
            Posture::Sit => "sitting",
        };
        return Err(MethodError::training(
            method,
            capture,
            format!(
                "no {which} frames among {} usable training frames ({skipped} frames had non-finite joints); \
                 rule: {}",
                other,
                describe(set, cfg.sit_ratio)["rule"].as_str().unwrap_or_default()
            ),
        ));
    }
    let pose: Pose = sum
        .iter()
        .map(|s| [s[0] / used as f64, s[1] / used as f64, s[2] / used as f64])
        .collect();
    let (sitting, standing) = match posture {
        Posture::Sit => (used, other),
        Posture::Stand => (other, used),
    };
    let params = serde_json::json!({
        "sequences": seqs.len(),
        "frames_averaged": used,
        "sitting_frames": sitting,
        "standing_frames": standing,
        "skipped_frames": skipped,
        "posture_rule": describe(set, cfg.sit_ratio),
    });
    let artifact = AverageArtifact {
        format: 1,
        method: method.to_string(),
        capture,
        joint_set: set,
        pose: pose.clone(),
    };
    let pose = PersonCentricPose::new(pose);
    Ok((AveragePart { pose }, artifact, params))
}

pub fn load(path: &Path, posture: Posture, capture: Capture) -> Result<AveragePart, MethodError> {
    let a: AverageArtifact = crate::store::read_json(path)?;
    let set = capture.joint_set();
    if a.format != 1 || a.method != posture.method() || a.capture != capture || a.joint_set != set {
        return Err(MethodError::artifact(
            path,
            format!(
                "holds a {} {} model (format {}), expected {} {capture}",
                a.method,
                a.capture,
                a.format,
                posture.method()
            ),
        ));
    }
    if !finite_pose(&a.pose, set.len()) {
        return Err(MethodError::artifact(
            path,
            format!("the pose must have {} finite joints", set.len()),
        ));
    }
    Ok(AveragePart {
        pose: PersonCentricPose::new(a.pose),
    })
}
