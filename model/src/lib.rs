//! The You2Me model (Ng, Xiang, Joo, Grauman: "You2Me: Inferring Body Pose in Egocentric
//! Video via First and Second Person Interactions", CVPR 2020) and every variant the paper
//! reports, trained and run on CPU with candle.
//!
//! # The model
//! * **Quantisation** ([`quant`]): k-means over person-centric poses, K_upp clusters of the
//!   upper-body joints and K_bot of the lower-body joints (`JointSet::upper()/lower()`); the
//!   vocabulary is saved (`<capture>/vocab.json`) and its quantisation error is reported in
//!   the model card, in cm (one shoulder width = 30 cm).
//! * **Network** ([`net`]): per frame b_t = m_t (135 homography numbers) (+) o_t (50 OpenPose
//!   numbers) (+) x_t (+) z_t, x_t = BatchNorm(W_x s_t) (E), z_t = the embedding (E) of the
//!   previous frame's cluster (the average training pose's at t = 0); a 2-layer LSTM (D); a
//!   linear layer to K logits; sequence cross-entropy. One network for the upper and one for
//!   the lower body; a frame's pose is the upper centroid joined with the lower centroid.
//! * **Training**: windows of W frames, 32 apart (the official windowing), batches of B,
//!   Adam at `lr` for the first half of the epochs and `lr_late` after, teacher forcing
//!   (optionally with a fraction `prev_noise` of previous-frame inputs replaced by labels of
//!   random frames; 0, the paper's setting, by default; or, with `own_feedback`, the
//!   network's own previous outputs, decoded before each step); checkpoints after every epoch,
//!   resumed on restart ([`mod@train`] module docs).
//! * **Test time**: greedy argmax fed back frame by frame with an incremental LSTM step
//!   ([`infer`] module docs), whole sequences or block by block ([`ModelStepper`]: the LSTM
//!   state carries over, and a block of any size gives the same bits).
//! * **CPU training**: each LSTM layer (input projection, recurrence, hand-written BPTT) and
//!   the output layer with its loss are single candle ops (`lstm`, `head` modules), Adam runs on
//!   plain vectors, and at small sizes the upper and lower networks train side by side, one per
//!   core. Weights are initialised from a ChaCha stream, so a seed fixes the model.
//!
//! # Variants ([`METHODS`])
//! `ours`; `ours-no-ot` (o_t removed); `ours-no-xt` (x_t removed); `ours-no-both`;
//! `ours-single` (one network over `k_single` full-body clusters, paper supplement);
//! `ours-regression` (one network with a linear head regressing the 3J person-centric
//! coordinates under a mean-squared error, fed its previous frame's coordinates).
//! The second-person source at test time (paper Table 3) is an [`OtSource`]; the GT-3D source
//! needs a model trained with `"ot_input": "gt3d"`, whose [`Method::predict`] then uses GT 3D
//! (every other model's uses OpenPose).
//!
//! # Model folder
//! `model.json` (the baselines' [`ModelCard`], written last, so a folder with a card is
//! complete) and per trained capture `<capture>/part.json` (inputs, normalisation, networks),
//! `<capture>/vocab.json`, `<capture>/<net>.safetensors` (final weights) and
//! `<capture>/<net>.ckpt.safetensors` (the resumable checkpoint). Kinect and Panoptic have
//! different skeletons, so each capture trains its own networks and a prediction uses the
//! part of the sequence's capture. Reloaded models predict bit-identically.
//!
//! # Where this differs from the paper, and why
//! * The scene feature s_t is whatever the ingest stored (the built-in 64-d feature unless
//!   ResNet features were imported); x_t is dropped, with a note in the card, when the
//!   training data has none.
//! * m_t, o_t and s_t are standardised with training statistics (clamped to +-10): the raw
//!   homography stack mixes values near 1 with translations of tens of pixels, and raw
//!   OpenPose coordinates all sit near 0.5 ([`features`] module docs).
//! * Networks too large for a core's L2 cache (the paper's size) decode with half-precision
//!   weights, sums in f32 ([`infer::HALF_ABOVE_BYTES`]); training and small networks are f32.
//! * The global gradient norm is clipped (`clip_grad_norm`, 5 by default; 0 turns it off).
//! * Training frames are those whose ground truth has every joint finite and, for Panoptic,
//!   no joint with a negative confidence; the others are masked out of the loss and of the
//!   k-means.
//! * The `small` preset uses a larger learning rate (3e-3, then 3e-4) since it trains for
//!   only a few epochs.
//!
//! It must never depend on `eval`, `reports` or `you2me-deconvnet`; the pieces it shares with
//! DeconvNet live in `you2me-nn`.

mod cell;
pub mod config;
pub mod error;
pub mod features;
mod head;
mod heap;
pub mod infer;
mod kernels;
pub mod lift;
mod lstm;
pub mod net;
mod openpose;
pub mod quant;
mod store;
pub mod synthetic;
pub mod train;

#[cfg(test)]
mod tests;

pub use config::{Config, OtInput};
pub use error::ModelError;

use features::{
    assemble, gt3d_rows, native_rows, InputSpec, Inputs, Standardiser, M_DIM, OPENPOSE_DIM,
};
use infer::{Decoded, InferNet, Init};
use net::{Head, Net, NetShape};
use quant::{joined_error_cm, Codebook};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicUsize;
use std::time::Instant;
use you2me_baselines::{Method, MethodError, ModelCard, MODEL_CARD_FILE};
use you2me_core::format::SequenceData;
use you2me_core::{Capture, JointSet, MethodId, PersonCentricPose, Pose};

mod fit;
mod load;
mod stepper;
pub use fit::*;
pub use load::*;
pub use stepper::*;

/// The method names this crate trains.
pub const METHODS: &[&str] = &[
    MethodId::Ours.name(),
    MethodId::OursNoOt.name(),
    MethodId::OursNoXt.name(),
    MethodId::OursNoBoth.name(),
    MethodId::OursSingle.name(),
    MethodId::OursRegression.name(),
];

const PART_FORMAT: u32 = 1;
const PART_FILE: &str = "part.json";
const VOCAB_FILE: &str = "vocab.json";
const NET_FORMAT: &str = "you2me-model-net-1";
/// Largest gate tensor (window x batch x 4D) for which two networks train concurrently.
const CONCURRENT_MAX_ELEMENTS: usize = 1 << 20;

/// How poses are represented at the output.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Output {
    /// Upper and lower networks over K_upp / K_bot clusters (the paper's model).
    Split,
    /// One network over full-body clusters (`ours-single`).
    Single,
    /// One network regressing coordinates (`ours-regression`).
    Regression,
}

/// What a method name means.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Variant {
    pub use_ot: bool,
    pub use_xt: bool,
    pub output: Output,
}

impl Variant {
    pub fn of(method: &str) -> Option<Variant> {
        let v = |use_ot, use_xt, output| {
            Some(Variant {
                use_ot,
                use_xt,
                output,
            })
        };
        match MethodId::parse(method)? {
            MethodId::Ours => v(true, true, Output::Split),
            MethodId::OursNoOt => v(false, true, Output::Split),
            MethodId::OursNoXt => v(true, false, Output::Split),
            MethodId::OursNoBoth => v(false, false, Output::Split),
            MethodId::OursSingle => v(true, true, Output::Single),
            MethodId::OursRegression => v(true, true, Output::Regression),
            _ => None,
        }
    }
}

/// Where o_t comes from at test time (paper Table 3).
#[derive(Debug, Clone, PartialEq)]
pub enum OtSource {
    /// The interactee's OpenPose keypoints of the sequence (the default).
    OpenPose,
    /// The interactee's 3D ground truth (needs a model trained with `"ot_input": "gt3d"`).
    GroundTruth3d,
    /// The average standing o_t of the training set, every frame.
    Still,
    /// An empty detection every frame (OpenPose: all zeros; GT 3D: every joint missing).
    Zero,
    /// o_t rows of another sequence (of another activity), supplied by the caller, cycled or
    /// truncated to the sequence's length.
    Random { rows: Vec<Vec<f64>> },
}

impl OtSource {
    pub fn name(&self) -> &'static str {
        match self {
            OtSource::OpenPose => "openpose",
            OtSource::GroundTruth3d => "gt3d",
            OtSource::Still => "still",
            OtSource::Zero => "zero",
            OtSource::Random { .. } => "random",
        }
    }
    /// The sources that need nothing from the caller, by CLI name.
    pub fn parse(name: &str) -> Option<OtSource> {
        match name {
            "openpose" => Some(OtSource::OpenPose),
            "gt3d" => Some(OtSource::GroundTruth3d),
            "still" => Some(OtSource::Still),
            "zero" => Some(OtSource::Zero),
            _ => None,
        }
    }
}

/// One network of a part, as saved in `part.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct NetMeta {
    name: String,
    shape: NetShape,
    bn_eps: f64,
    file: String,
    /// Index into the vocabulary's codebooks (classification networks).
    codebook: Option<usize>,
    /// Previous-frame coordinates at t = 0 (regression: the average training pose).
    init_coords: Option<Vec<f32>>,
    /// [`Config::pose_feedback`]; written only when `false`, so older parts read as `true`.
    #[serde(
        default = "crate::config::yes",
        skip_serializing_if = "crate::config::is_yes"
    )]
    pose_feedback: bool,
    /// [`Config::expected_pose`]; written only when `true`, so older parts read as `false`.
    #[serde(default, skip_serializing_if = "crate::config::is_no")]
    expected_pose: bool,
}

/// `<capture>/part.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct PartMeta {
    format: u32,
    method: String,
    capture: Capture,
    joint_set: JointSet,
    variant: Variant,
    inputs: InputSpec,
    nets: Vec<NetMeta>,
    /// The average training pose.
    mean_pose: Pose,
    notes: Vec<String>,
}

/// `<capture>/vocab.json`: the pose clusters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Vocabulary {
    pub format: u32,
    pub capture: Capture,
    pub joint_set: JointSet,
    pub codebooks: Vec<Codebook>,
    /// Mean per-joint distance (cm) of the training poses to their best joined quantised pose.
    pub joined_error_cm: f64,
}

struct Part {
    meta: PartMeta,
    vocab: Option<Vocabulary>,
    nets: Vec<InferNet>,
}

/// A trained (loaded) You2Me model: one part per trained capture.
pub struct You2MeModel {
    name: String,
    dir: PathBuf,
    card: ModelCard,
    parts: BTreeMap<Capture, Part>,
}

fn finite_pose(pose: &[[f64; 3]], joints: usize) -> bool {
    pose.len() == joints && pose.iter().all(|p| p.iter().all(|v| v.is_finite()))
}

fn flat32(pose: &[[f64; 3]]) -> Vec<f32> {
    pose.iter()
        .flat_map(|p| p.iter().map(|&v| v as f32))
        .collect()
}
