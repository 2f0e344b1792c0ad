//! The MCAP layout of one ingested sequence (documented for users in `docs/FORMAT.md`).
//!
//! Ingest writes it with [`SequenceWriter`]; methods and evaluation read it with
//! [`load_sequence`]. Exact numbers travel as JSON (`serde_json` with round-trip floats, so an
//! f64 comes back bit-identical); NaN, which JSON cannot carry, is written as `null`.
//! Viewer channels use Foxglove's well-known schemas (`foxglove.CompressedImage`,
//! `foxglove.SceneUpdate`) in their JSON encoding.

use crate::error::{CoreError, Result};
use crate::frame::BodyFrame;
use crate::pose::{Joints, PersonCentricPose, ReleasedPose};
use crate::sequence::{Activity, Capture};
use crate::skeleton::{unflatten, JointSet};
use base64::Engine;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

mod frame_file;
mod images;
mod inspect;
mod read;
mod records;
mod write;
pub use frame_file::FrameMcap;
pub use images::*;
pub use inspect::*;
pub use read::*;
pub use records::*;
pub use write::*;

pub mod topics {
    /// Wearer pose in the person-centric frame (exact, for training and clean scoring).
    pub const WEARER_PERSON_CENTRIC: &str = "/wearer/pose_person_centric";
    /// Wearer pose exactly as released (the original scoring needs it).
    pub const WEARER_RELEASED: &str = "/wearer/pose_released";
    /// Interactee 3D pose as released (Kinect `gt-interactee`, the other Panoptic body).
    pub const INTERACTEE_RELEASED: &str = "/interactee/pose_released";
    /// The interactee's OpenPose BODY_25 detection in the ego frame.
    pub const INTERACTEE_KEYPOINTS: &str = "/interactee/keypoints_2d";
    /// The 135-number homography stack of the frame.
    pub const HOMOGRAPHY: &str = "/camera/homography";
    /// The scene feature s_t.
    pub const SCENE_FEATURE: &str = "/camera/scene_feature";
    /// The ego frame, JPEG passed through.
    pub const IMAGE: &str = "/camera/image";
    /// Both skeletons for 3D viewers.
    pub const SCENE: &str = "/viz/skeletons";
}

pub const SCHEMA_POSE: &str = "you2me.Pose3D";
pub const SCHEMA_KEYPOINTS: &str = "you2me.Keypoints2D";
pub const SCHEMA_HOMOGRAPHY: &str = "you2me.HomographyStack";
pub const SCHEMA_SCENE_FEATURE: &str = "you2me.SceneFeature";
pub const METADATA_NAME: &str = "you2me.sequence";

/// Nanoseconds of frame `n` (1-based) at 30 fps; frame 1 is at t = 0.
pub fn frame_time_ns(frame: u32, fps: f64) -> u64 {
    ((frame.saturating_sub(1)) as f64 * 1e9 / fps).round() as u64
}

fn to_nullable(values: &[f64]) -> Vec<Option<f64>> {
    values
        .iter()
        .map(|v| if v.is_finite() { Some(*v) } else { None })
        .collect()
}

fn from_nullable(values: &[Option<f64>]) -> Vec<f64> {
    values.iter().map(|v| v.unwrap_or(f64::NAN)).collect()
}

/// The convention a `you2me.Pose3D` message's positions are in (ARCHITECTURE.md, "Coordinates").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PoseCoordinates {
    /// As the release ships them (Kinect: normalised, +y up; Panoptic: cm, +y down).
    Released,
    /// The wearer's person-centric frame: chest origin, (forward, left, up), shoulder units.
    PersonCentric,
}

/// `you2me.Pose3D`: one skeleton of one frame.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PoseMsg {
    pub frame: u32,
    pub joint_set: JointSet,
    pub coordinates: PoseCoordinates,
    /// 3J numbers, x y z per joint; `null` where the value is not a number.
    pub positions: Vec<Option<f64>>,
    /// Per-joint confidence where the capture has one (Panoptic; < 0 = invalid).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub confidence: Option<Vec<f64>>,
    /// For person-centric poses: the transform from released coordinates.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub body_frame: Option<BodyFrame>,
    /// Panoptic body id this pose came from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub body_id: Option<i64>,
}

/// `you2me.Keypoints2D`: the chosen interactee detection.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct KeypointsMsg {
    pub frame: u32,
    pub image_width: u32,
    pub image_height: u32,
    /// People in the OpenPose file; `None` when the file was missing.
    pub people: Option<u32>,
    /// Index of the chosen detection in `people`.
    pub chosen: Option<u32>,
    /// 75 numbers (x, y, confidence) in pixels of the frame; zeros when undetected.
    pub keypoints: Vec<f64>,
}

impl KeypointsMsg {
    /// o_t: 50 numbers, x / width and y / height, 0 for undetected joints (paper, Sec. 3.3).
    pub fn normalised(&self) -> Vec<f64> {
        let mut out = Vec::with_capacity(50);
        for k in self.keypoints.chunks_exact(3) {
            if k[2] > 0.0 {
                out.push(k[0] / self.image_width as f64);
                out.push(k[1] / self.image_height as f64);
            } else {
                out.push(0.0);
                out.push(0.0);
            }
        }
        out
    }
    /// Fraction of the 25 keypoints that were detected.
    pub fn visible_fraction(&self) -> f64 {
        self.keypoints
            .chunks_exact(3)
            .filter(|k| k[2] > 0.0)
            .count() as f64
            / 25.0
    }
}

/// `you2me.HomographyStack`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct HomographyMsg {
    pub frame: u32,
    /// `shipped`, `recomputed`, or `identity` (no file existed for this frame).
    pub source: String,
    /// 135 numbers: 15 pairwise homographies oldest first, each column-major, H11 = 1.
    pub values: Vec<f64>,
}

/// `you2me.SceneFeature`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SceneFeatureMsg {
    pub frame: u32,
    pub extractor: String,
    pub values: Vec<f32>,
}

/// How the Panoptic camera wearer was chosen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WearerChoice {
    /// Panoptic body id of the wearer.
    pub body_id: i64,
    /// Body id of the interactee.
    pub interactee_id: Option<i64>,
    /// `override` (from --wearer-map) or the automatic rule's name.
    pub rule: String,
    /// Score margin of the rule (larger = clearer); `None` for overrides.
    pub score: Option<f64>,
    /// Human-readable detail.
    pub detail: String,
}

/// The metadata record of a sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SequenceMeta {
    pub sequence: String,
    pub capture: Capture,
    pub activity: Activity,
    pub frames: u32,
    pub fps: f64,
    pub image_width: u32,
    pub image_height: u32,
    pub has_interactee_3d: bool,
    pub has_images: bool,
    pub homography_layout: String,
    pub scene_extractor: Option<String>,
    pub scene_dim: Option<u32>,
    pub openpose_scale: String,
    pub wearer: Option<WearerChoice>,
    /// sha256 over each group of source files (e.g. `frames`, `gt-egopose`).
    pub source_hashes: BTreeMap<String, String>,
    pub warnings: Vec<String>,
    pub tool_version: String,
    /// How a raw, unsynchronised recording was aligned (absent for release sequences).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sync: Option<SyncInfo>,
    /// The Kinect streams' estimated sensor tilts that `ingest --level-kinect` removed
    /// (absent when the poses are in the sensor's axes, as released).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub levelled: Option<Levelled>,
}

/// The roll of one skeleton stream's sensor about its optical axis, as estimated and removed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Tilt {
    /// The floor normal's lean towards the sensor's +x, degrees.
    pub roll_deg: f64,
    /// The frames the estimate is made from.
    pub frames: usize,
}

/// What `ingest --level-kinect` did to a sequence: each stream's tilt, removed from its poses.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Levelled {
    pub wearer: Tilt,
    pub interactee: Option<Tilt>,
}

/// The alignment of a raw recording's skeleton stream to its video:
/// `skeleton_s = offset_s + rate * video_s`, video frame i (0-based) at `i / fps`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SyncInfo {
    pub offset_s: f64,
    pub rate: f64,
    /// How the offset was found (`"estimated"` or `"override"` in the JSON).
    pub method: SyncMethod,
    /// Normalised correlation at the estimate (also computed for overrides).
    pub confidence: Option<f64>,
    /// Best over second-best separated correlation peak (estimates only).
    pub peak_ratio: Option<f64>,
    /// The video file, relative to the sequence folder.
    pub video: String,
    /// Frames the video holds.
    pub video_frames: u32,
    /// The video frame (0-based) that became frame 1 of this sequence.
    pub first_video_frame: u32,
}

/// How a raw recording's clock offset was found ([`SyncInfo::method`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SyncMethod {
    /// From the correlation of the camera's and the trunk's rotation.
    Estimated,
    /// Given by the user (`--offset`).
    Override,
}

/// Per-frame keypoints and features of a loaded sequence.
#[derive(Debug, Clone)]
pub struct SequenceData {
    pub meta: SequenceMeta,
    /// Wearer as released (NaN where the file had no number).
    pub wearer_released: Vec<ReleasedPose>,
    /// Per-joint confidence (Panoptic only).
    pub wearer_confidence: Option<Vec<Vec<f64>>>,
    /// Wearer in the person-centric frame; NaN where the frame was undefined.
    pub wearer_pc: Vec<PersonCentricPose>,
    pub body_frames: Vec<Option<BodyFrame>>,
    pub interactee_released: Option<Vec<ReleasedPose>>,
    pub keypoints: Vec<KeypointsMsg>,
    pub homography: Vec<Vec<f64>>,
    pub scene: Option<Vec<Vec<f32>>>,
    /// Index (0-based) of this value's first frame in its sequence: 0 for a whole sequence,
    /// the block's start for a block of [`stream_sequence`].
    pub first_frame: usize,
}

impl SequenceData {
    pub fn frames(&self) -> usize {
        self.wearer_pc.len()
    }
    pub fn joint_set(&self) -> JointSet {
        self.meta.capture.joint_set()
    }

    /// Frames `start..end` (clamped) of this value as a block of its own, `first_frame` set
    /// accordingly: what [`stream_sequence`] would have given for that range.
    pub fn frames_range(&self, start: usize, end: usize) -> SequenceData {
        let end = end.min(self.frames());
        let start = start.min(end);
        SequenceData {
            meta: self.meta.clone(),
            wearer_released: self.wearer_released[start..end].to_vec(),
            wearer_confidence: self
                .wearer_confidence
                .as_ref()
                .map(|c| c[start..end].to_vec()),
            wearer_pc: self.wearer_pc[start..end].to_vec(),
            body_frames: self
                .body_frames
                .get(start..end)
                .map(<[_]>::to_vec)
                .unwrap_or_default(),
            interactee_released: self
                .interactee_released
                .as_ref()
                .map(|v| v[start..end].to_vec()),
            keypoints: self.keypoints[start..end].to_vec(),
            homography: self.homography[start..end].to_vec(),
            scene: self.scene.as_ref().map(|v| v[start..end].to_vec()),
            first_frame: self.first_frame + start,
        }
    }
}

#[cfg(test)]
mod block_tests;
#[cfg(test)]
mod fuzz_regressions;

#[cfg(test)]
mod sync_method_tests {
    use super::SyncMethod;

    #[test]
    fn sync_methods_keep_their_json_names() {
        for (m, name) in [
            (SyncMethod::Estimated, "\"estimated\""),
            (SyncMethod::Override, "\"override\""),
        ] {
            assert_eq!(serde_json::to_string(&m).unwrap(), name);
            assert_eq!(serde_json::from_str::<SyncMethod>(name).unwrap(), m);
        }
    }
}
