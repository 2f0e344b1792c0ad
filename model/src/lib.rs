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
//!   random frames; 0, the paper's setting, by default); checkpoints after every epoch,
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
use you2me_core::{Capture, JointSet, MethodId, Pose};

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

fn train_command_hint(method: &str) -> String {
    format!(
        "train one with `you2me-bench train --method {method} --config gt3d.json --out DIR` where gt3d.json holds \
         {{\"ot_input\": \"gt3d\"}} (plus any other settings), then evaluate that folder with --ot-source gt3d"
    )
}

/// Train `method` on `train` and write the model folder `out` (created if needed). Each
/// capture present in `train` gets its own networks. `config` is a JSON object (see
/// [`Config::from_json`]). `progress(epoch, total_epochs, loss)` is called after every epoch
/// of every network, counting epochs over all networks of all captures (epochs restored from
/// a checkpoint count as done; the upper and lower networks train concurrently, so their
/// calls interleave, from two threads). Training resumes from the checkpoints in `out` when
/// they match the data, seed and config (the epoch count may grow).
pub fn train(
    method: &str,
    train: &[SequenceData],
    config: Option<&serde_json::Value>,
    seed: u64,
    out: &Path,
    progress: &(dyn Fn(usize, usize, f64) + Sync),
) -> Result<ModelCard, ModelError> {
    train_model(method, train, config, seed, out, progress).map(|(_, card)| card)
}

/// [`train()`], also returning the trained model as it is in memory (it predicts exactly what
/// [`load`] of the folder predicts).
pub fn train_model(
    method: &str,
    train: &[SequenceData],
    config: Option<&serde_json::Value>,
    seed: u64,
    out: &Path,
    progress: &(dyn Fn(usize, usize, f64) + Sync),
) -> Result<(You2MeModel, ModelCard), ModelError> {
    let start = Instant::now();
    let _keep = heap::KeepLargeBuffers::new();
    let variant =
        Variant::of(method).ok_or_else(|| ModelError::UnknownMethod(method.to_string()))?;
    let cfg = Config::from_json(method, config)?;
    if train.is_empty() {
        return Err(ModelError::NoTrainingData {
            method: method.to_string(),
        });
    }
    let mut by_capture: BTreeMap<Capture, Vec<&SequenceData>> = BTreeMap::new();
    for seq in train {
        check_sequence(method, seq)?;
        by_capture.entry(seq.meta.capture).or_default().push(seq);
    }
    std::fs::create_dir_all(out).map_err(|e| ModelError::io(out, e))?;
    // Until the new card is written the folder is incomplete: never leave an old card beside
    // half-replaced parts.
    let card_path = out.join(MODEL_CARD_FILE);
    if card_path.exists() {
        std::fs::remove_file(&card_path).map_err(|e| ModelError::io(&card_path, e))?;
    }
    let nets_per_capture = match variant.output {
        Output::Split => 2,
        Output::Single | Output::Regression => 1,
    };
    let total = cfg.epochs * nets_per_capture * by_capture.len();
    let mut params = serde_json::Map::new();
    let mut parts = BTreeMap::new();
    let counter = AtomicUsize::new(0);
    for (&capture, seqs) in &by_capture {
        let dir = out.join(capture.name());
        std::fs::create_dir_all(&dir).map_err(|e| ModelError::io(&dir, e))?;
        you2me_core::atomic::sweep_temporaries(&dir);
        let (p, part) = train_capture(
            method, variant, &cfg, seed, capture, seqs, &dir, &counter, total, progress,
        )?;
        params.insert(capture.name().into(), p);
        parts.insert(capture, part);
    }
    // A part of a capture this model was not trained on (left by an earlier run) would be
    // misleading beside the new card.
    for capture in Capture::ALL {
        if !by_capture.contains_key(&capture) {
            let stale = out.join(capture.name()).join(PART_FILE);
            if stale.exists() {
                std::fs::remove_file(&stale).map_err(|e| ModelError::io(&stale, e))?;
            }
        }
    }
    let card = ModelCard {
        method: method.to_string(),
        tool_version: you2me_core::TOOL_VERSION.to_string(),
        config: serde_json::to_value(&cfg)
            .map_err(|e| ModelError::config(method, e.to_string()))?,
        train_sequences: train
            .iter()
            .map(|s| (s.meta.capture, s.meta.sequence.clone()))
            .collect(),
        parameters: serde_json::json!({
            "seed": seed,
            "variant": variant,
            "captures": params,
        }),
        training_seconds: start.elapsed().as_secs_f64(),
    };
    store::write_json(&card_path, &card)?;
    Ok((
        You2MeModel {
            name: method.to_string(),
            dir: out.to_path_buf(),
            card: card.clone(),
            parts,
        },
        card,
    ))
}

fn check_sequence(method: &str, seq: &SequenceData) -> Result<(), ModelError> {
    let j = seq.joint_set().len();
    let name = &seq.meta.sequence;
    if let Some(i) = seq.wearer_pc.iter().position(|p| p.len() != j) {
        return Err(ModelError::sequence(
            name,
            format!(
                "{method}: frame {}: person-centric pose has {} joints, {} has {j}",
                i + 1,
                seq.wearer_pc[i].len(),
                seq.meta.capture
            ),
        ));
    }
    let n = seq.frames();
    if seq.homography.len() != n || seq.keypoints.len() != n {
        return Err(ModelError::sequence(
            name,
            format!(
                "{n} poses but {} homography stacks and {} keypoint records",
                seq.homography.len(),
                seq.keypoints.len()
            ),
        ));
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn train_capture(
    method: &str,
    variant: Variant,
    cfg: &Config,
    seed: u64,
    capture: Capture,
    seqs: &[&SequenceData],
    dir: &Path,
    counter: &AtomicUsize,
    total: usize,
    progress: &(dyn Fn(usize, usize, f64) + Sync),
) -> Result<(serde_json::Value, Part), ModelError> {
    let set = capture.joint_set();
    let j = set.len();
    let mut notes = Vec::new();

    // Ground truth: a frame counts when every joint is finite and, where the capture has
    // confidences (Panoptic), none is negative (the release's mark of an invalid joint).
    let valid: Vec<Vec<bool>> = seqs
        .iter()
        .map(|s| {
            s.wearer_pc
                .iter()
                .enumerate()
                .map(|(t, p)| {
                    let conf_ok = s
                        .wearer_confidence
                        .as_ref()
                        .and_then(|c| c.get(t))
                        .is_none_or(|c| c.iter().all(|&v| v >= 0.0));
                    finite_pose(p, j) && conf_ok
                })
                .collect()
        })
        .collect();
    let poses: Vec<&Pose> = seqs
        .iter()
        .zip(&valid)
        .flat_map(|(s, v)| {
            s.wearer_pc
                .iter()
                .zip(v)
                .filter(|(_, ok)| **ok)
                .map(|(p, _)| p)
        })
        .collect();
    let frames: usize = seqs.iter().map(|s| s.frames()).sum();
    if poses.is_empty() {
        return Err(ModelError::training(
            method,
            capture,
            format!(
                "none of the {frames} training frames has a pose with every joint finite and valid"
            ),
        ));
    }
    let mut mean_pose: Pose = vec![[0.0; 3]; j];
    for p in &poses {
        for (m, q) in mean_pose.iter_mut().zip(p.iter()) {
            for c in 0..3 {
                m[c] += q[c];
            }
        }
    }
    for m in mean_pose.iter_mut() {
        for v in m.iter_mut() {
            *v /= poses.len() as f64;
        }
    }

    // o_t (the lifted input from the keypoints its lifter was fitted on, read once)
    let (lifter, lifted_rows) = if variant.use_ot && cfg.ot_input == OtInput::OpenposeLifted {
        let needs = "`ot_input: openpose_lifted` fits its lifter on every training sequence's interactee 3D ground truth";
        let mut pairs = Vec::new();
        for s in seqs {
            let gt = gt3d_rows(s)
                .map_err(|e| ModelError::training(method, capture, format!("{e}; {needs}")))?;
            pairs.push((features::openpose_rows(s)?, gt));
        }
        let lifter = lift::Lifter::fit(
            pairs
                .iter()
                .flat_map(|(r, g)| r.iter().zip(g).map(|(a, b)| (a.as_slice(), b.as_slice()))),
            3 * j,
        )
        .map_err(|e| ModelError::training(method, capture, format!("openpose_lifted: {e}")))?;
        notes.push(format!(
            "o_t lifter fitted on {} training frames: RMS error {:.4} per coordinate (person-centric units), {:.1} % of the variance explained",
            lifter.frames,
            lifter.train_mse.sqrt(),
            100.0 * (1.0 - lifter.train_mse / lifter.target_var.max(f64::MIN_POSITIVE))
        ));
        let rows: Vec<Vec<Vec<f64>>> = pairs
            .iter()
            .map(|(raw, _)| raw.iter().map(|r| lifter.apply(r)).collect())
            .collect();
        (Some(lifter), Some(rows))
    } else {
        (None, None)
    };
    let ot_rows: Vec<Vec<Vec<f64>>> = if let Some(rows) = lifted_rows {
        rows
    } else if variant.use_ot {
        let mut rows = Vec::new();
        for s in seqs {
            rows.push(native_rows(cfg.ot_input, lifter.as_ref(), s).map_err(
                |e| match cfg.ot_input {
                    OtInput::Gt3d => ModelError::training(
                        method,
                        capture,
                        format!("{e}; `ot_input: gt3d` needs every training sequence to have it"),
                    ),
                    OtInput::Openpose
                    | OtInput::OpenposeCentred
                    | OtInput::OpenposeArticulation
                    | OtInput::OpenposeLifted => e,
                },
            )?);
        }
        rows
    } else {
        Vec::new()
    };
    let ot_dim = if !variant.use_ot {
        0
    } else {
        match cfg.ot_input {
            OtInput::Openpose => OPENPOSE_DIM,
            OtInput::OpenposeCentred => features::CENTRED_DIM,
            OtInput::OpenposeArticulation => OPENPOSE_DIM,
            OtInput::Gt3d | OtInput::OpenposeLifted => 3 * j,
        }
    };

    // s_t
    let mut scene_dim = 0;
    let mut scene_extractor = None;
    if variant.use_xt {
        let with: Vec<&&SequenceData> = seqs.iter().filter(|s| s.scene.is_some()).collect();
        if with.is_empty() {
            notes.push("x_t dropped: no training sequence has a scene feature".to_string());
        } else if with.len() < seqs.len() {
            let missing = seqs
                .iter()
                .find(|s| s.scene.is_none())
                .map(|s| s.meta.sequence.clone())
                .unwrap_or_default();
            return Err(ModelError::training(
                method,
                capture,
                format!("sequence {missing} has no scene feature while others do; re-ingest it with the same scene extractor"),
            ));
        } else {
            let first = with[0];
            scene_extractor = first.meta.scene_extractor.clone();
            scene_dim = first
                .scene
                .as_ref()
                .and_then(|s| s.first())
                .map(|r| r.len())
                .unwrap_or(0);
            if scene_dim == 0 {
                return Err(ModelError::training(
                    method,
                    capture,
                    format!("sequence {}: empty scene feature", first.meta.sequence),
                ));
            }
            for s in seqs {
                if s.meta.scene_extractor != scene_extractor {
                    return Err(ModelError::training(
                        method,
                        capture,
                        format!(
                            "sequence {} has scene features from {:?}, sequence {} from {:?}",
                            s.meta.sequence,
                            s.meta.scene_extractor,
                            first.meta.sequence,
                            scene_extractor
                        ),
                    ));
                }
            }
        }
    }

    // Normalisation, fitted on the training frames.
    let m_norm = Standardiser::fit(
        seqs.iter()
            .flat_map(|s| s.homography.iter().map(|h| h.as_slice())),
        M_DIM,
    );
    let o_norm = variant.use_ot.then(|| {
        Standardiser::fit(
            ot_rows.iter().flat_map(|r| r.iter().map(|x| x.as_slice())),
            ot_dim,
        )
    });
    let s_norm = if scene_dim > 0 {
        let rows: Vec<Vec<f64>> = seqs
            .iter()
            .flat_map(|s| {
                s.scene
                    .iter()
                    .flatten()
                    .map(|r| r.iter().map(|&v| v as f64).collect())
            })
            .collect();
        Some(Standardiser::fit(
            rows.iter().map(|r| r.as_slice()),
            scene_dim,
        ))
    } else {
        None
    };
    let still_ot = if variant.use_ot {
        features::still_ot(cfg.ot_input, seqs, &ot_rows, ot_dim)?
    } else {
        Vec::new()
    };
    let spec = InputSpec {
        use_ot: variant.use_ot,
        ot_input: cfg.ot_input,
        ot_dim,
        scene_dim,
        scene_extractor,
        m_norm,
        o_norm,
        s_norm,
        still_ot,
        lifter,
        ot_frame: cfg
            .ot_input
            .is_3d()
            .then(|| features::OT_FRAME_INTERACTEE.to_string()),
    };
    let inputs: Vec<Inputs> = seqs
        .iter()
        .enumerate()
        .map(|(i, s)| {
            assemble(
                &spec,
                s,
                if variant.use_ot {
                    Some(ot_rows[i].as_slice())
                } else {
                    None
                },
            )
        })
        .collect::<Result<_, _>>()?;

    // Quantisation.
    let mut codebooks = Vec::new();
    let mut frame_labels: Vec<Vec<u32>> = Vec::new(); // per codebook, over `poses`
    let all_joints: Vec<usize> = (0..j).collect();
    let books: Vec<(&str, &[usize], usize)> = match variant.output {
        Output::Split => vec![
            ("upper", set.upper(), cfg.k_upper),
            ("lower", set.lower(), cfg.k_lower),
        ],
        Output::Single => vec![("full", all_joints.as_slice(), cfg.k_single)],
        Output::Regression => Vec::new(),
    };
    for (name, joints, k) in books {
        let kseed = store_mix(seed, &format!("kmeans/{}/{name}", capture.name()));
        let (cb, labels) =
            Codebook::fit(name, joints, &poses, &mean_pose, k, cfg.kmeans_iters, kseed)?;
        codebooks.push(cb);
        frame_labels.push(labels);
    }
    let vocab = (!codebooks.is_empty()).then(|| Vocabulary {
        format: PART_FORMAT,
        capture,
        joint_set: set,
        joined_error_cm: joined_error_cm(&codebooks, &poses, &frame_labels),
        codebooks: codebooks.clone(),
    });

    // Per-sequence labels: scatter the per-valid-frame labels back to frames.
    let per_seq_labels = |labels: &[u32]| -> Vec<Vec<u32>> {
        let mut out = Vec::new();
        let mut k = 0;
        for v in &valid {
            let mut l = vec![0u32; v.len()];
            for (t, ok) in v.iter().enumerate() {
                if *ok {
                    l[t] = labels[k];
                    k += 1;
                }
            }
            out.push(l);
        }
        out
    };

    let windows: Vec<(usize, usize, usize)> = seqs
        .iter()
        .enumerate()
        .flat_map(|(i, s)| {
            features::windows(s.frames(), cfg.window, cfg.window_step)
                .into_iter()
                .map(move |(a, l)| (i, a, l))
        })
        .collect();
    let static_dim = spec.static_dim();
    let mut net_metas = Vec::new();
    let mut reports = serde_json::Map::new();
    let mut trained: Vec<(String, Net)> = Vec::new();
    let mut jobs_out = Vec::new();
    match variant.output {
        Output::Split | Output::Single => {
            for (ci, cb) in codebooks.iter().enumerate() {
                let labels = per_seq_labels(&frame_labels[ci]);
                let shape = NetShape {
                    static_dim,
                    scene_dim,
                    embed: cfg.embed,
                    hidden: cfg.hidden,
                    head: Head::Classify { k: cb.k() },
                };
                let net_seqs = seqs
                    .iter()
                    .enumerate()
                    .map(|(i, s)| train::NetSeq {
                        name: &s.meta.sequence,
                        inputs: &inputs[i],
                        labels: train::Labels::Clusters {
                            prev: train::teacher_forced_clusters(
                                &labels[i],
                                &valid[i],
                                cb.init as u32,
                            ),
                            target: labels[i].clone(),
                        },
                        valid: &valid[i],
                    })
                    .collect();
                jobs_out.push((cb.name.clone(), shape, Some(ci), None, net_seqs));
            }
        }
        Output::Regression => {
            let dim = 3 * j;
            let init = flat32(&mean_pose);
            let shape = NetShape {
                static_dim,
                scene_dim,
                embed: cfg.embed,
                hidden: cfg.hidden,
                head: Head::Regress { dim },
            };
            let net_seqs = seqs
                .iter()
                .enumerate()
                .map(|(i, s)| {
                    let target: Vec<f32> = s
                        .wearer_pc
                        .iter()
                        .zip(&valid[i])
                        .flat_map(|(p, ok)| if *ok { flat32(p) } else { vec![0.0; dim] })
                        .collect();
                    train::NetSeq {
                        name: &s.meta.sequence,
                        inputs: &inputs[i],
                        labels: train::Labels::Coords {
                            prev: train::teacher_forced_coords(&target, &valid[i], &init),
                            target,
                            dim,
                        },
                        valid: &valid[i],
                    }
                })
                .collect();
            jobs_out.push(("full".to_string(), shape, None, Some(init), net_seqs));
        }
    }
    let jobs: Vec<(train::Job, Option<usize>, Option<Vec<f32>>)> = jobs_out
        .into_iter()
        .map(|(name, shape, codebook, init_coords, net_seqs)| {
            let checkpoint = train::checkpoint_path(dir, &name);
            (
                train::Job {
                    method,
                    capture,
                    net_name: name,
                    shape,
                    cfg,
                    seed,
                    seqs: net_seqs,
                    windows: windows.clone(),
                    checkpoint,
                },
                codebook,
                init_coords,
            )
        })
        .collect();
    // The upper and lower networks are independent: at small sizes train them side by side,
    // one per core. At large sizes candle's own threads (matrix products, and the pool that
    // runs its large elementwise ops) already use both cores, and two networks would fight
    // over that pool.
    let concurrent = cfg.window * cfg.batch * 4 * cfg.hidden <= CONCURRENT_MAX_ELEMENTS;
    let mut prepared = Vec::new();
    for (job, _, _) in &jobs {
        let p = train::prepare(job)?;
        counter.fetch_add(p.epochs_done(), std::sync::atomic::Ordering::SeqCst);
        prepared.push(p);
    }
    let mut prepared = prepared.into_iter();
    let results: Vec<Result<(Net, train::Report), ModelError>> =
        match (jobs.as_slice(), prepared.next(), prepared.next()) {
            ([a, b], Some(pa), Some(pb)) if concurrent => {
                let (ra, rb) = rayon::join(
                    || train::train_net(&a.0, pa, counter, total, progress),
                    || train::train_net(&b.0, pb, counter, total, progress),
                );
                vec![ra, rb]
            }
            (js, pa, pb) => js
                .iter()
                .zip(pa.into_iter().chain(pb))
                .map(|(j, p)| train::train_net(&j.0, p, counter, total, progress))
                .collect(),
        };
    for ((job, codebook, init_coords), r) in jobs.iter().zip(results) {
        let (net, report) = r?;
        let name = job.net_name.clone();
        reports.insert(
            name.clone(),
            serde_json::to_value(&report).unwrap_or(serde_json::Value::Null),
        );
        net_metas.push(NetMeta {
            name: name.clone(),
            shape: job.shape,
            bn_eps: cfg.bn_eps,
            file: format!("{name}.safetensors"),
            codebook: *codebook,
            init_coords: init_coords.clone(),
        });
        trained.push((name, net));
    }

    // Save: networks and vocabulary first, part.json last within the capture.
    for ((_, net), meta) in trained.iter().zip(&net_metas) {
        let mut m = HashMap::new();
        m.insert("format".to_string(), NET_FORMAT.to_string());
        m.insert("net".to_string(), meta.name.clone());
        store::write_tensors(&dir.join(&meta.file), &net.tensors("")?, m)?;
    }
    if let Some(v) = &vocab {
        store::write_json(&dir.join(VOCAB_FILE), v)?;
    }
    let part = PartMeta {
        format: PART_FORMAT,
        method: method.to_string(),
        capture,
        joint_set: set,
        variant,
        inputs: spec,
        nets: net_metas,
        mean_pose,
        notes: notes.clone(),
    };
    store::write_json(&dir.join(PART_FILE), &part)?;

    let quant = vocab.as_ref().map(|v| {
        serde_json::json!({
            "codebooks": v.codebooks.iter().map(|c| serde_json::json!({
                "name": c.name, "joints": c.joints.len(), "init_cluster": c.init, "error": c.error,
            })).collect::<Vec<_>>(),
            "mean_distance_to_nearest_cluster_cm": v.codebooks.iter().map(|c| (c.name.clone(), c.error.mean_joint_cm)).collect::<BTreeMap<_, _>>(),
            "joined_quantised_to_continuous_cm": v.joined_error_cm,
        })
    });
    let parameter_count: usize = part.nets.iter().map(|n| n.shape.parameter_count()).sum();
    let params = serde_json::json!({
        "sequences": seqs.len(),
        "frames": frames,
        "valid_frames": poses.len(),
        "windows": windows.len(),
        "inputs": {
            "m_t": M_DIM,
            "o_t": part.inputs.ot_dim,
            "o_t_input": if variant.use_ot { serde_json::to_value(cfg.ot_input).unwrap_or_default() } else { serde_json::Value::Null },
            "s_t": part.inputs.scene_dim,
            "scene_extractor": part.inputs.scene_extractor,
        },
        "quantisation": quant,
        "networks": reports,
        "parameter_count": parameter_count,
        "notes": notes,
    });
    let nets = trained
        .iter()
        .map(|(_, net)| InferNet::new(net))
        .collect::<Result<Vec<_>, _>>()?;
    Ok((
        params,
        Part {
            meta: part,
            vocab,
            nets,
        },
    ))
}

fn store_mix(seed: u64, tag: &str) -> u64 {
    let mut h = store::Fnv::default();
    h.u64(seed);
    h.str(tag);
    h.finish()
}

/// Load a model folder written by [`train()`].
pub fn load(dir: &Path) -> Result<You2MeModel, ModelError> {
    let card_path = dir.join(MODEL_CARD_FILE);
    let card: ModelCard = store::read_json(&card_path)?;
    let variant = Variant::of(&card.method).ok_or_else(|| {
        ModelError::artifact(
            &card_path,
            format!(
                "method {:?} is not a You2Me method ({})",
                card.method,
                METHODS.join(", ")
            ),
        )
    })?;
    let mut captures: Vec<Capture> = card.train_sequences.iter().map(|(c, _)| *c).collect();
    captures.sort();
    captures.dedup();
    if captures.is_empty() {
        return Err(ModelError::artifact(
            &card_path,
            "the card lists no training sequences",
        ));
    }
    let mut parts = BTreeMap::new();
    for capture in captures {
        let cdir = dir.join(capture.name());
        let part_path = cdir.join(PART_FILE);
        let meta: PartMeta = store::read_json(&part_path)?;
        if meta.format != PART_FORMAT
            || meta.method != card.method
            || meta.capture != capture
            || meta.joint_set != capture.joint_set()
            || meta.variant != variant
        {
            return Err(ModelError::artifact(
                &part_path,
                format!(
                    "holds a {} {} part (format {}), expected {} {capture} (format {PART_FORMAT})",
                    meta.method, meta.capture, meta.format, card.method
                ),
            ));
        }
        let j = capture.joint_set().len();
        if meta.mean_pose.len() != j || meta.inputs.m_norm.dim() != M_DIM {
            return Err(ModelError::artifact(&part_path, "inconsistent sizes"));
        }
        if meta.inputs.use_ot
            && meta.inputs.ot_input.is_3d()
            && meta.inputs.ot_frame.as_deref() != Some(features::OT_FRAME_INTERACTEE)
        {
            return Err(ModelError::artifact(
                &part_path,
                "its 3D o_t was expressed in the wearer's ground-truth frame by an older version (a leak of the \
                 wearer's heading); retrain it",
            ));
        }
        let vocab: Option<Vocabulary> = match variant.output {
            Output::Regression => None,
            _ => {
                let vp = cdir.join(VOCAB_FILE);
                let v: Vocabulary = store::read_json(&vp)?;
                for cb in &v.codebooks {
                    if cb.joints.iter().any(|&x| x >= j)
                        || cb.centroids.iter().any(|c| c.len() != 3 * cb.joints.len())
                        || cb.centroids.is_empty()
                    {
                        return Err(ModelError::artifact(
                            &vp,
                            format!(
                                "codebook {} does not fit the {} joints",
                                cb.name,
                                capture.joint_set().len()
                            ),
                        ));
                    }
                }
                Some(v)
            }
        };
        let mut nets = Vec::new();
        for nm in &meta.nets {
            let path = cdir.join(&nm.file);
            let (tensors, m) = store::read_tensors(&path)?;
            if m.get("format").map(String::as_str) != Some(NET_FORMAT) {
                return Err(ModelError::artifact(
                    &path,
                    "not a network file of this version",
                ));
            }
            if nm.shape.static_dim != meta.inputs.static_dim()
                || nm.shape.scene_dim != meta.inputs.scene_dim
            {
                return Err(ModelError::artifact(
                    &part_path,
                    format!("network {} does not match the inputs", nm.name),
                ));
            }
            match (nm.shape.head, nm.codebook, &vocab) {
                (Head::Classify { k }, Some(ci), Some(v))
                    if v.codebooks.get(ci).map(|c| c.k()) == Some(k) => {}
                (Head::Regress { dim }, None, None)
                    if dim == 3 * j && nm.init_coords.as_ref().map(|c| c.len()) == Some(dim) => {}
                _ => {
                    return Err(ModelError::artifact(
                        &part_path,
                        format!("network {} does not match the vocabulary", nm.name),
                    ))
                }
            }
            let net = Net::from_tensors(nm.shape, nm.bn_eps, &tensors, "", &path)?;
            nets.push(InferNet::new(&net)?);
        }
        let expected = match variant.output {
            Output::Split => 2,
            _ => 1,
        };
        if nets.len() != expected {
            return Err(ModelError::artifact(
                &part_path,
                format!("{} networks, expected {expected}", nets.len()),
            ));
        }
        parts.insert(capture, Part { meta, vocab, nets });
    }
    Ok(You2MeModel {
        name: card.method.clone(),
        dir: dir.to_path_buf(),
        card,
        parts,
    })
}

impl You2MeModel {
    pub fn card(&self) -> &ModelCard {
        &self.card
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The o_t input the part of `capture` was trained on (`None` without o_t or part).
    pub fn ot_input(&self, capture: Capture) -> Option<OtInput> {
        self.parts
            .get(&capture)
            .filter(|p| p.meta.inputs.use_ot)
            .map(|p| p.meta.inputs.ot_input)
    }

    /// The o_t rows of `other` in this model's representation, for a `Random` source (the
    /// lifted input goes through the model's own lifter).
    pub fn random_ot_rows(
        &self,
        capture: Capture,
        other: &SequenceData,
    ) -> Result<Vec<Vec<f64>>, ModelError> {
        match self.parts.get(&capture).filter(|p| p.meta.inputs.use_ot) {
            Some(p) => native_rows(p.meta.inputs.ot_input, p.meta.inputs.lifter.as_ref(), other),
            None => native_rows(OtInput::Openpose, None, other),
        }
    }

    /// The vocabulary of a capture's part (classification variants).
    pub fn vocabulary(&self, capture: Capture) -> Option<&Vocabulary> {
        self.parts.get(&capture).and_then(|p| p.vocab.as_ref())
    }

    /// The source [`Method::predict`] uses: the model's own training input (OpenPose unless
    /// it was trained on GT 3D, which cannot take OpenPose keypoints).
    pub fn default_source(&self, capture: Capture) -> OtSource {
        match self.ot_input(capture) {
            Some(OtInput::Gt3d) => OtSource::GroundTruth3d,
            _ => OtSource::OpenPose,
        }
    }

    /// Predict the wearer's person-centric pose of every frame, with o_t from `ot`. Models
    /// without o_t (`ours-no-ot`, `ours-no-both`) ignore `ot`.
    pub fn predict_with(&self, seq: &SequenceData, ot: &OtSource) -> Result<Vec<Pose>, ModelError> {
        self.stepper_with(seq.meta.capture, ot.clone())?.step(seq)
    }

    /// Predict a sequence of `capture` block by block ([`ModelStepper::step`]), with o_t from `ot`.
    pub fn stepper_with(
        &self,
        capture: Capture,
        ot: OtSource,
    ) -> Result<ModelStepper<'_>, ModelError> {
        let part = self
            .parts
            .get(&capture)
            .ok_or_else(|| ModelError::MissingCapture {
                dir: self.dir.clone(),
                capture,
            })?;
        let states = part
            .nets
            .iter()
            .zip(&part.meta.nets)
            .map(|(net, nm)| {
                let init = match (&nm.init_coords, nm.codebook, &part.vocab) {
                    (Some(c), _, _) => Init::Coords(c.clone()),
                    (None, Some(ci), Some(v)) => Init::Cluster(v.codebooks[ci].init),
                    _ => Init::Cluster(0),
                };
                net.start(&init)
            })
            .collect();
        Ok(ModelStepper {
            model: self,
            part,
            ot,
            states,
        })
    }

    fn ot_rows(
        &self,
        part: &Part,
        seq: &SequenceData,
        ot: &OtSource,
    ) -> Result<Vec<Vec<f64>>, ModelError> {
        let spec = &part.meta.inputs;
        let n = seq.frames();
        match ot {
            OtSource::OpenPose => {
                if spec.ot_input == OtInput::Gt3d {
                    return Err(ModelError::ot(
                        ot.name(),
                        format!(
                            "the model in {} was trained on the interactee's 3D ground truth (ot_input gt3d) and cannot take \
                             OpenPose keypoints; predict with the gt3d source, or use a model trained on OpenPose o_t",
                            self.dir.display()
                        ),
                    ));
                }
                if spec.ot_input == OtInput::OpenposeLifted
                    && !spec
                        .lifter
                        .as_ref()
                        .is_some_and(|l| l.is_consistent() && l.outputs == spec.ot_dim)
                {
                    return Err(ModelError::artifact(&self.dir, "the model uses openpose_lifted o_t but its lifter is missing or does not fit its sizes"));
                }
                native_rows(spec.ot_input, spec.lifter.as_ref(), seq)
            }
            OtSource::GroundTruth3d => {
                if spec.ot_input != OtInput::Gt3d {
                    return Err(ModelError::ot(
                        ot.name(),
                        format!(
                            "the model in {} was trained on OpenPose o_t; GT-3D o_t needs a model trained with it: {}",
                            self.dir.display(),
                            train_command_hint(&self.name)
                        ),
                    ));
                }
                gt3d_rows(seq)
            }
            OtSource::Still => Ok(vec![spec.still_ot.clone(); n]),
            OtSource::Zero => Ok(vec![
                match spec.ot_input {
                    OtInput::Openpose
                    | OtInput::OpenposeCentred
                    | OtInput::OpenposeArticulation => vec![0.0; spec.ot_dim],
                    // unknown, as a frame without a detection lifts to
                    OtInput::Gt3d | OtInput::OpenposeLifted => vec![f64::NAN; spec.ot_dim],
                };
                n
            ]),
            OtSource::Random { rows } => {
                if rows.is_empty() {
                    return Err(ModelError::ot(ot.name(), "no o_t rows were given"));
                }
                if let Some(i) = rows.iter().position(|r| r.len() != spec.ot_dim) {
                    return Err(ModelError::ot(
                        ot.name(),
                        format!(
                            "row {i} has {} numbers; this model takes {} per frame",
                            rows[i].len(),
                            spec.ot_dim
                        ),
                    ));
                }
                // cycled over the whole sequence, so a block continues where the last one ended
                let first = seq.first_frame;
                Ok((0..n)
                    .map(|t| rows[(first + t) % rows.len()].clone())
                    .collect())
            }
        }
    }
}

impl Method for You2MeModel {
    fn name(&self) -> &str {
        &self.name
    }
    fn predict(&self, seq: &SequenceData) -> Result<Vec<Pose>, MethodError> {
        let source = self.default_source(seq.meta.capture);
        self.predict_with(seq, &source)
            .map_err(|e| error::to_method_error(e, &seq.meta.sequence))
    }
    fn stepper(
        &self,
        capture: Capture,
    ) -> Result<Option<Box<dyn you2me_baselines::FrameStepper + '_>>, MethodError> {
        let stepper = self
            .stepper_with(capture, self.default_source(capture))
            .map_err(|e| error::to_method_error(e, capture.name()))?;
        Ok(Some(Box::new(stepper)))
    }
}

/// One sequence's decoding in progress: the o_t source and, per network, where its LSTMs
/// stand. Frames must come in order; blocks of any size give the poses of the whole.
pub struct ModelStepper<'a> {
    model: &'a You2MeModel,
    part: &'a Part,
    ot: OtSource,
    states: Vec<infer::DecodeState>,
}

impl ModelStepper<'_> {
    /// The person-centric poses of the block's frames.
    pub fn step(&mut self, block: &SequenceData) -> Result<Vec<Pose>, ModelError> {
        let part = self.part;
        let n = block.frames();
        if n == 0 {
            return Ok(Vec::new());
        }
        let rows = if part.meta.inputs.use_ot {
            Some(self.model.ot_rows(part, block, &self.ot)?)
        } else {
            None
        };
        let inputs = assemble(&part.meta.inputs, block, rows.as_deref())?;
        // Projected PRE_ROWS frames at a time, counted from the sequence's first frame, so that
        // every frame meets the same product whatever the block size (and memory holds one
        // chunk of projections, not the sequence's).
        let decode =
            |net: &InferNet, state: &mut infer::DecodeState| -> Result<Decoded, ModelError> {
                let mut parts = Vec::new();
                let mut t = 0;
                while t < n {
                    let lead = (block.first_frame + t) % infer::PRE_ROWS;
                    let len = (infer::PRE_ROWS - lead).min(n - t);
                    let pre = net.precompute_rows(&inputs, t, lead)?;
                    parts.push(
                        net.decode_more(state, &pre[lead * net.gates()..], len, None)
                            .0,
                    );
                    t += len;
                }
                Ok(Decoded::concat(parts))
            };
        let decoded: Vec<Decoded> = match self.states.as_mut_slice() {
            [a, b] => {
                let (x, y) = rayon::join(|| decode(&part.nets[0], a), || decode(&part.nets[1], b));
                vec![x?, y?]
            }
            [a] => vec![decode(&part.nets[0], a)?],
            _ => {
                return Err(ModelError::artifact(
                    &self.model.dir,
                    "internal: a model part has neither one nor two networks",
                ))
            }
        };
        let j = block.joint_set().len();
        let mut out: Vec<Pose> = vec![part.meta.mean_pose.clone(); n];
        for (i, d) in decoded.iter().enumerate() {
            match d {
                Decoded::Clusters(ids) => {
                    let (Some(v), Some(ci)) = (&part.vocab, part.meta.nets[i].codebook) else {
                        return Err(ModelError::artifact(
                            &self.model.dir,
                            "internal: classification network without codebook",
                        ));
                    };
                    let cb = &v.codebooks[ci];
                    out.par_iter_mut()
                        .zip(ids.par_iter())
                        .for_each(|(p, &c)| cb.fill(c as usize, p));
                }
                Decoded::Coords(c) => {
                    for (t, p) in out.iter_mut().enumerate() {
                        for (jj, q) in p.iter_mut().enumerate().take(j) {
                            for k in 0..3 {
                                q[k] = c[t * 3 * j + 3 * jj + k] as f64;
                            }
                        }
                    }
                }
            }
        }
        Ok(out)
    }
}

impl you2me_baselines::FrameStepper for ModelStepper<'_> {
    fn step(&mut self, block: &SequenceData) -> Result<Vec<Pose>, MethodError> {
        ModelStepper::step(self, block).map_err(|e| error::to_method_error(e, &block.meta.sequence))
    }
}
