//! DeconvNet (Xiao, Wu & Wei, ECCV 2018, "Simple Baselines for Human Pose Estimation and
//! Tracking") as You2Me used it: a baseline that sees only the ego frame and regresses the
//! wearer's 3D pose in the person-centric frame (shoulder widths; forward, left, up).
//!
//! # Network
//! * a ResNet backbone (stem convolution + BatchNorm + ReLU + 2x2 max pool, then residual
//!   stages, the first at stride 1 and each later one at stride 2): ResNet-50 (bottleneck
//!   blocks 3-4-6-3, widths 64-128-256-512) in the `paper` preset, a tiny ResNet (three basic
//!   blocks of 16/32/32 channels) in the `small` preset;
//! * `deconv_layers` (3) blocks of a 4x4 stride-2 transposed convolution (`deconv_filters`
//!   filters: 256 in `paper`, 16 in `small`), BatchNorm and ReLU;
//! * the head: Simple Baselines ends with a 1x1 convolution to J heatmaps; You2Me changed "the
//!   output space for 3D joints", which we read as a regression over the 3J person-centric
//!   coordinates: a 1x1 convolution to `head_channels` maps, average pooling to a
//!   `head_grid` x `head_grid` grid (so that where things are in the image survives, unlike a
//!   global pool), flatten, and a linear layer to 3J.
//!
//! # Training
//! From scratch (no pretrained weights can be downloaded here), on every frame whose
//! person-centric pose is finite, with Adam and the mean squared error of the coordinates
//! standardised per coordinate over the training frames (so that the zero output is the mean
//! pose). Frames are decoded with OpenCV at reduced size, resized to `input_size` squared
//! (aspect ratio not kept) and normalised with the ImageNet mean and std. The frame order
//! of every epoch is a ChaCha stream seeded from (seed, capture, epoch), weights are drawn
//! from a ChaCha stream, so the same inputs and seed give the same model. Differences from
//! the original: 2x2 (not 3x3) stem pool, because candle can only differentiate pools whose
//! kernel equals their stride; Kaiming (not N(0, 0.001)) initialisation of the deconvolutions,
//! since there is no pretrained backbone whose features a tiny init would preserve.
//!
//! # Model folder
//! One network per capture (the Kinect and Panoptic skeletons differ): `<capture>.safetensors`
//! (weights, BatchNorm running statistics, target mean/std; config in its metadata), the
//! per-epoch checkpoint `<capture>.checkpoint.safetensors` (weights, Adam moments, losses; a
//! rerun with the same inputs and config, the epoch count aside, resumes after the last
//! finished epoch), and `model.json` (the [`ModelCard`], method `deconvnet`), written last.
//! Every file goes to a temporary name and is renamed.
//!
//! It must never depend on `eval`, `reports` or `you2me-model`; the pieces it shares with the
//! You2Me model live in `you2me-nn`.

pub mod config;
pub mod error;
pub mod image;
mod net;
mod store;

#[cfg(test)]
mod tests;

pub use config::Config;
pub use error::DeconvError;

use candle_core::{DType, Device, Tensor};
use error::TensorCtx;
use net::Net;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::time::Instant;
use store::{mix, read_tensors, write_tensors, Fnv};

mod fit;
pub(crate) use fit::*;

/// A training sequence with its frames' JPEG bytes (`.1[i]` = frame i + 1).
pub type TrainingSequence = (SequenceData, Vec<Vec<u8>>);
use you2me_baselines::{MethodError, ModelCard};
use you2me_core::format::{ImageStream, SequenceData};
use you2me_core::{Capture, MethodId, PersonCentricPose};
use you2me_nn::{Adam, AdamSettings};

/// The method name in model cards.
pub const METHOD: &str = MethodId::DeconvNet.name();
const MODEL_FORMAT: &str = "you2me-deconvnet-model-1";
const CKPT_FORMAT: &str = "you2me-deconvnet-checkpoint-1";
/// Adam's constants (no gradient clipping, as in Simple Baselines).
const ADAM: AdamSettings = AdamSettings {
    beta1: 0.9,
    beta2: 0.999,
    eps: 1e-8,
    clip_grad_norm: 0.0,
};

fn optimiser_error(e: you2me_nn::NnError) -> DeconvError {
    DeconvError::Tensor {
        context: "optimiser".into(),
        source: candle_core::Error::Msg(e.to_string()),
    }
}

fn model_path(dir: &Path, capture: Capture) -> PathBuf {
    dir.join(format!("{}.safetensors", capture.name()))
}

fn checkpoint_path(dir: &Path, capture: Capture) -> PathBuf {
    dir.join(format!("{}.checkpoint.safetensors", capture.name()))
}

/// One capture's trained network.
struct Part {
    net: Net,
    mean: Vec<f32>,
    std: Vec<f32>,
}

/// A trained (or loaded) DeconvNet: one network per trained capture.
pub struct DeconvNet {
    dir: PathBuf,
    config: Config,
    parts: BTreeMap<Capture, Part>,
}

impl DeconvNet {
    pub fn name(&self) -> &str {
        METHOD
    }

    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The person-centric pose of every frame of `seq` from its frames (`jpegs[i]` = frame
    /// i + 1), in the joint set of the sequence's capture.
    pub fn predict_frames(
        &self,
        seq: &SequenceData,
        jpegs: &[Vec<u8>],
    ) -> Result<Vec<PersonCentricPose>, DeconvError> {
        let name = &seq.meta.sequence;
        let part = self.part(seq.meta.capture)?;
        if jpegs.len() != seq.frames() {
            return Err(DeconvError::sequence(
                name,
                format!("{} frames but {} images", seq.frames(), jpegs.len()),
            ));
        }
        let hint = (seq.meta.image_width, seq.meta.image_height);
        let chunk = part.chunk_frames();
        let mut out = Vec::with_capacity(jpegs.len());
        for (c, block) in jpegs.chunks(chunk).enumerate() {
            out.extend(part.predict_chunk(name, hint, block, c * chunk)?);
        }
        Ok(out)
    }

    /// A stepper for one sequence of `capture` whose frames come from `images`: it predicts
    /// the same chunks of frames as [`DeconvNet::predict_frames`] (so the same poses, bit for
    /// bit) and holds at most one chunk of frames.
    pub fn stepper(
        &self,
        capture: Capture,
        images: ImageStream,
    ) -> Result<DeconvStepper<'_>, DeconvError> {
        Ok(DeconvStepper {
            part: self.part(capture)?,
            images,
            waiting: Vec::new(),
            first: 0,
            sequence: None,
        })
    }

    fn part(&self, capture: Capture) -> Result<&Part, DeconvError> {
        self.parts
            .get(&capture)
            .ok_or_else(|| DeconvError::MissingCapture {
                dir: self.dir.clone(),
                capture,
            })
    }
}

impl Part {
    /// Frames per forward pass. Fixed per input size, not per block: a batch's rows can round
    /// differently with the batch's size, so every path cuts a sequence into the same chunks.
    fn chunk_frames(&self) -> usize {
        if self.net.cfg.input_size >= 128 {
            8
        } else {
            64
        }
    }

    /// The poses of consecutive frames from `first` (0-based, for error messages) on.
    fn predict_chunk(
        &self,
        name: &str,
        hint: (u32, u32),
        jpegs: &[Vec<u8>],
        first: usize,
    ) -> Result<Vec<PersonCentricPose>, DeconvError> {
        let size = self.net.cfg.input_size;
        let frames = image::decode_all(name, jpegs, hint, size).map_err(|e| match e {
            DeconvError::Frame {
                sequence,
                frame,
                message,
            } => DeconvError::Frame {
                sequence,
                frame: frame + first,
                message,
            },
            other => other,
        })?;
        let refs: Vec<&[u8]> = frames.iter().map(|f| f.as_slice()).collect();
        let x = image::batch(&refs, size)?;
        let (y, _) = self.net.forward(&x, false)?;
        let rows = y.to_vec2::<f32>().ctx("prediction")?;
        let j = self.net.dim / 3;
        Ok(rows
            .iter()
            .map(|row| {
                PersonCentricPose::new(
                    (0..j)
                        .map(|k| {
                            let v = |d: usize| {
                                (row[3 * k + d] * self.std[3 * k + d] + self.mean[3 * k + d]) as f64
                            };
                            [v(0), v(1), v(2)]
                        })
                        .collect(),
                )
            })
            .collect())
    }
}

/// Predicts a sequence block by block from its [`ImageStream`] (see [`DeconvNet::stepper`]):
/// it answers a chunk's frames once the chunk is complete, the last chunk at the end.
pub struct DeconvStepper<'a> {
    part: &'a Part,
    images: ImageStream,
    /// The frames of the chunk being filled, from frame `first` (0-based) on.
    waiting: Vec<Vec<u8>>,
    first: usize,
    /// The sequence's name and image size, from its first block.
    sequence: Option<(String, (u32, u32))>,
}

impl DeconvStepper<'_> {
    pub fn step(&mut self, block: &SequenceData) -> Result<Vec<PersonCentricPose>, DeconvError> {
        let meta = &block.meta;
        let (name, hint) = self
            .sequence
            .get_or_insert_with(|| (meta.sequence.clone(), (meta.image_width, meta.image_height)))
            .clone();
        let chunk = self.part.chunk_frames();
        let mut out = Vec::new();
        for _ in 0..block.frames() {
            self.waiting.push(self.images.next_frame()?);
            if self.waiting.len() == chunk {
                out.extend(
                    self.part
                        .predict_chunk(&name, hint, &self.waiting, self.first)?,
                );
                self.first += chunk;
                self.waiting.clear();
            }
        }
        Ok(out)
    }

    pub fn finish(&mut self) -> Result<Vec<PersonCentricPose>, DeconvError> {
        let Some((name, hint)) = self.sequence.clone() else {
            return Ok(Vec::new());
        };
        if self.waiting.is_empty() {
            return Ok(Vec::new());
        }
        let out = self
            .part
            .predict_chunk(&name, hint, &self.waiting, self.first)?;
        self.first += self.waiting.len();
        self.waiting.clear();
        Ok(out)
    }
}

impl you2me_baselines::FrameStepper for DeconvStepper<'_> {
    fn step(&mut self, block: &SequenceData) -> Result<Vec<PersonCentricPose>, MethodError> {
        DeconvStepper::step(self, block).map_err(|e| e.into_method_error(&block.meta.sequence))
    }
    fn finish(&mut self) -> Result<Vec<PersonCentricPose>, MethodError> {
        let sequence = self
            .sequence
            .as_ref()
            .map(|s| s.0.clone())
            .unwrap_or_default();
        DeconvStepper::finish(self).map_err(|e| e.into_method_error(&sequence))
    }
}

/// Train DeconvNet on `train` (each sequence with its frames' JPEG bytes, `jpegs[i]` = frame
/// i + 1) and save the model folder `out` (created if needed); one network per capture.
/// `config`: `None`/`null` = the `small` preset, or `{"preset": "small" | "paper", ...field
/// overrides}` (unknown keys are errors). `progress(epochs_done, total_epochs, mean_loss)` is
/// called after every epoch (epochs counted over all captures).
pub fn train(
    train: &[(SequenceData, Vec<Vec<u8>>)],
    config: Option<&serde_json::Value>,
    seed: u64,
    out: &Path,
    progress: &(dyn Fn(usize, usize, f64) + Sync),
) -> Result<ModelCard, DeconvError> {
    train_model(train, config, seed, out, progress).map(|(_, card)| card)
}

/// [`train`], also returning the trained model.
pub fn train_model(
    train: &[(SequenceData, Vec<Vec<u8>>)],
    config: Option<&serde_json::Value>,
    seed: u64,
    out: &Path,
    progress: &(dyn Fn(usize, usize, f64) + Sync),
) -> Result<(DeconvNet, ModelCard), DeconvError> {
    let start = Instant::now();
    let cfg = Config::from_json(config)?;
    if train.is_empty() {
        return Err(DeconvError::NoTrainingData);
    }
    let mut by_capture: BTreeMap<Capture, Vec<&TrainingSequence>> = BTreeMap::new();
    for item in train {
        by_capture
            .entry(item.0.meta.capture)
            .or_default()
            .push(item);
    }
    std::fs::create_dir_all(out).map_err(|e| DeconvError::io(out, e))?;
    let total = cfg.epochs * by_capture.len();
    let mut parts = BTreeMap::new();
    let mut params = serde_json::Map::new();
    for (k, (&capture, seqs)) in by_capture.iter().enumerate() {
        let data = gather(capture, seqs, &cfg)?;
        let (part, p) = train_capture(&data, &cfg, seed, out, k * cfg.epochs, total, progress)?;
        params.insert(capture.name().into(), p);
        parts.insert(capture, part);
    }
    for (&capture, part) in &parts {
        save_part(&model_path(out, capture), capture, part)?;
    }
    for capture in Capture::ALL {
        if !parts.contains_key(&capture) {
            let p = model_path(out, capture);
            if p.exists() {
                std::fs::remove_file(&p).map_err(|e| DeconvError::io(&p, e))?;
            }
        }
    }
    let card = ModelCard {
        method: METHOD.to_string(),
        tool_version: you2me_core::TOOL_VERSION.to_string(),
        config: serde_json::to_value(&cfg).map_err(|e| DeconvError::config(e.to_string()))?,
        train_sequences: train
            .iter()
            .map(|(s, _)| (s.meta.capture, s.meta.sequence.clone()))
            .collect(),
        parameters: serde_json::json!({ "seed": seed, "captures": params }),
        training_seconds: start.elapsed().as_secs_f64(),
    };
    you2me_core::atomic::write_json(&out.join(you2me_baselines::MODEL_CARD_FILE), &card)?;
    Ok((
        DeconvNet {
            dir: out.to_path_buf(),
            config: cfg,
            parts,
        },
        card,
    ))
}

/// Read a model folder written by [`train`].
pub fn load(dir: &Path) -> Result<DeconvNet, DeconvError> {
    let card_path = dir.join(you2me_baselines::MODEL_CARD_FILE);
    let card = you2me_baselines::read_card(dir)?;
    if card.method != METHOD {
        return Err(DeconvError::artifact(
            &card_path,
            format!("method {:?} is not {METHOD}", card.method),
        ));
    }
    let config: Config = serde_json::from_value(card.config.clone())
        .map_err(|e| DeconvError::artifact(&card_path, format!("config: {e}")))?;
    config
        .validate()
        .map_err(|e| DeconvError::artifact(&card_path, e.to_string()))?;
    let mut captures: Vec<Capture> = card.train_sequences.iter().map(|(c, _)| *c).collect();
    captures.sort();
    captures.dedup();
    if captures.is_empty() {
        return Err(DeconvError::artifact(
            &card_path,
            "the card lists no training sequences",
        ));
    }
    let mut parts = BTreeMap::new();
    for capture in captures {
        let path = model_path(dir, capture);
        let (mut t, meta) = read_tensors(&path)?;
        if meta.get("format").map(String::as_str) != Some(MODEL_FORMAT) {
            return Err(DeconvError::artifact(
                &path,
                format!("not a {MODEL_FORMAT} file"),
            ));
        }
        let dim = 3 * capture.joint_set().len();
        let mut vec = |key: &str| -> Result<Vec<f32>, DeconvError> {
            let x = t
                .remove(key)
                .ok_or_else(|| DeconvError::artifact(&path, format!("missing tensor {key}")))?;
            let v = x
                .flatten_all()
                .and_then(|x| x.to_vec1::<f32>())
                .map_err(|e| DeconvError::artifact(&path, format!("{key}: {e}")))?;
            if v.len() != dim {
                return Err(DeconvError::artifact(
                    &path,
                    format!("{key} has {} values, {capture} needs {dim}", v.len()),
                ));
            }
            Ok(v)
        };
        let mean = vec("target.mean")?;
        let std = vec("target.std")?;
        let net = Net::from_saved(&config, dim, t, &path)?;
        parts.insert(capture, Part { net, mean, std });
    }
    Ok(DeconvNet {
        dir: dir.to_path_buf(),
        config,
        parts,
    })
}
