//! Every pose method of you2me-bench behind one interface.
//!
//! A trained method is a [`Method`]: given one ingested sequence ([`SequenceData`]) it predicts
//! the wearer's person-centric pose (units of shoulder widths, axes forward/left/up, origin at
//! the chest stand-in) for every frame, in the joint set of the sequence's capture. The CLI,
//! the evaluation and the You2Me model crate all go through this trait, so a method is scored
//! the same way whoever implements it.
//!
//! This crate holds the baselines of the You2Me paper:
//! * `stand` / `sit` ([`average`]): the mean standing / sitting training pose, every frame;
//! * `motiongraph` / `motiongraph2` ([`motiongraph`]): the reconstruction of Jiang & Grauman's
//!   MotionGraph (full-body K = 500, or upper/lower 700/100 quantisation);
//! * `external` ([`read_external`]): predictions made elsewhere, read from text files;
//!
//! and the shared pieces other methods reuse: [`kmeans`] (pose quantisation) and the posture
//! rule ([`posture`]).
//!
//! A model folder holds `model.json` (the [`ModelCard`]) and one model per capture
//! (`kinect.json`, `panoptic.json`, plus `<capture>.bin` arrays for the motion graphs): Kinect
//! and Panoptic have different skeletons, so each capture's training sequences train their own
//! model and a prediction picks the model of the sequence's capture. Every file is written to a
//! temporary name and renamed, and `model.json` is written last, so a folder with a card is
//! complete. Saved models reload to bit-identical predictions.
//!
//! It must never depend on `eval` or `reports` (a method never sees a score), nor on candle
//! (the networks live in `you2me-model` and `you2me-deconvnet`).

pub mod average;
pub mod error;
pub mod external;
pub mod kmeans;
mod linalg;
pub mod motiongraph;
pub mod posture;
mod store;

#[cfg(test)]
mod synth;
#[cfg(test)]
mod tests;

pub use error::MethodError;
pub use external::{
    check_no_extra_prediction, read_external, read_external_block, ExternalPredictions,
};

use average::{AverageConfig, Posture};
use motiongraph::{GraphConfig, Quantisation};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;
use you2me_core::format::SequenceData;
use you2me_core::{Capture, MethodId, PersonCentricPose};

/// A trained method: predicts the wearer's person-centric poses for a whole sequence (same
/// length as the sequence, joints of `seq.joint_set()`).
pub trait Method: Send + Sync {
    fn name(&self) -> &str;
    fn predict(&self, seq: &SequenceData) -> Result<Vec<PersonCentricPose>, MethodError>;
    /// A [`FrameStepper`] for one sequence of `capture`, so that a long sequence can be
    /// predicted block by block in bounded memory; `None` (the default) when the method needs
    /// the whole sequence at once.
    fn stepper(&self, capture: Capture) -> Result<Option<Box<dyn FrameStepper + '_>>, MethodError> {
        let _ = capture;
        Ok(None)
    }
}

/// Predicts one sequence block by block, in frame order: each block is a [`SequenceData`] of
/// consecutive frames (`first_frame` says where it starts). A method that looks ahead may
/// answer late: each call returns the poses of the next frames not answered yet (from none
/// up to every frame received), and [`FrameStepper::finish`] those left after the last
/// block. The poses of all calls together equal [`Method::predict`] of the whole sequence,
/// bit for bit, however the sequence is cut into blocks.
pub trait FrameStepper {
    fn step(&mut self, block: &SequenceData) -> Result<Vec<PersonCentricPose>, MethodError>;
    /// After the last block: the poses of the frames not answered yet.
    fn finish(&mut self) -> Result<Vec<PersonCentricPose>, MethodError> {
        Ok(Vec::new())
    }
}

/// The stepper of a method whose poses depend on each frame alone.
struct Framewise<'a, M: Method + ?Sized>(&'a M);

impl<M: Method + ?Sized> FrameStepper for Framewise<'_, M> {
    fn step(&mut self, block: &SequenceData) -> Result<Vec<PersonCentricPose>, MethodError> {
        self.0.predict(block)
    }
}

/// What is saved in every model folder as `model.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelCard {
    pub method: String,
    pub tool_version: String,
    /// The effective configuration (defaults filled in).
    pub config: serde_json::Value,
    pub train_sequences: Vec<(Capture, String)>,
    /// Every chosen parameter, shown in the report: `{"seed", "captures": {capture: {...}}}`.
    pub parameters: serde_json::Value,
    /// Wall-clock training time of this run. Not written to `model.json` (a seed must give
    /// byte-identical model folders); the CLI records it in `timing.json` beside it.
    #[serde(skip_serializing, default)]
    pub training_seconds: f64,
}

/// The methods [`train_baseline`] knows.
pub const BASELINES: [&str; 4] = [
    MethodId::Stand.name(),
    MethodId::Sit.name(),
    MethodId::MotionGraph.name(),
    MethodId::MotionGraph2.name(),
];
/// File name of the card in a model folder.
pub const MODEL_CARD_FILE: &str = "model.json";

/// One capture's part of a model.
pub(crate) trait CapturePart: Send + Sync {
    fn predict(&self, seq: &SequenceData) -> Result<Vec<PersonCentricPose>, MethodError>;
    /// Whether each frame's pose depends on that frame alone (see [`Method::stepper`]).
    fn framewise(&self) -> bool {
        false
    }
    /// A stepper of its own, for a part that is not framewise but can stream.
    fn stepper(&self) -> Option<Box<dyn FrameStepper + '_>> {
        None
    }
}

/// Whether a pose has `joints` joints, all finite.
pub(crate) fn finite_pose(pose: &[[f64; 3]], joints: usize) -> bool {
    pose.len() == joints && pose.iter().all(|p| p.iter().all(|v| v.is_finite()))
}

#[derive(Debug, Clone, Copy)]
enum Kind {
    Average(Posture),
    Graph(Quantisation),
}

fn kind(method: &str) -> Option<Kind> {
    match MethodId::parse(method)? {
        MethodId::Stand => Some(Kind::Average(Posture::Stand)),
        MethodId::Sit => Some(Kind::Average(Posture::Sit)),
        MethodId::MotionGraph => Some(Kind::Graph(Quantisation::Full)),
        MethodId::MotionGraph2 => Some(Kind::Graph(Quantisation::Split)),
        _ => None,
    }
}

/// A loaded (or freshly trained) baseline: one part per trained capture.
pub(crate) struct Baseline {
    name: String,
    dir: PathBuf,
    parts: BTreeMap<Capture, Box<dyn CapturePart>>,
}

impl Method for Baseline {
    fn name(&self) -> &str {
        &self.name
    }
    fn predict(&self, seq: &SequenceData) -> Result<Vec<PersonCentricPose>, MethodError> {
        let capture = seq.meta.capture;
        let part = self
            .parts
            .get(&capture)
            .ok_or_else(|| MethodError::MissingCapture {
                dir: self.dir.clone(),
                capture,
            })?;
        let out = part.predict(seq)?;
        if out.len() != seq.frames() {
            return Err(MethodError::sequence(
                &seq.meta.sequence,
                format!(
                    "{} predicted {} poses for {} frames",
                    self.name,
                    out.len(),
                    seq.frames()
                ),
            ));
        }
        Ok(out)
    }
    fn stepper(&self, capture: Capture) -> Result<Option<Box<dyn FrameStepper + '_>>, MethodError> {
        let part = self
            .parts
            .get(&capture)
            .ok_or_else(|| MethodError::MissingCapture {
                dir: self.dir.clone(),
                capture,
            })?;
        Ok(if part.framewise() {
            Some(Box::new(Framewise(self)))
        } else {
            part.stepper()
        })
    }
}

fn artifact_paths(dir: &Path, capture: Capture) -> (PathBuf, PathBuf) {
    (
        dir.join(format!("{}.json", capture.name())),
        dir.join(format!("{}.bin", capture.name())),
    )
}

/// The config object for `method`: `None` or `null` means all defaults; unknown keys are
/// errors (a misspelt key would otherwise be silently ignored).
fn parse_config<T: serde::de::DeserializeOwned + Default>(
    method: &str,
    config: Option<&serde_json::Value>,
) -> Result<T, MethodError> {
    match config {
        None | Some(serde_json::Value::Null) => Ok(T::default()),
        Some(v) => serde_json::from_value(v.clone())
            .map_err(|e| MethodError::config(method, e.to_string())),
    }
}

fn check_training_sequence(method: &str, seq: &SequenceData) -> Result<(), MethodError> {
    let j = seq.joint_set().len();
    if let Some(i) = seq.wearer_pc.iter().position(|p| p.len() != j) {
        return Err(MethodError::frame(
            &seq.meta.sequence,
            i,
            format!(
                "{method}: person-centric pose has {} joints, {} has {j}",
                seq.wearer_pc[i].len(),
                seq.meta.capture
            ),
        ));
    }
    Ok(())
}

/// Train `method` ("stand" | "sit" | "motiongraph" | "motiongraph2") on `train` and save the
/// model folder `out` (created if needed). Each capture present in `train` gets its own model.
pub fn train_baseline(
    method: &str,
    train: &[SequenceData],
    config: Option<&serde_json::Value>,
    seed: u64,
    out: &Path,
) -> Result<ModelCard, MethodError> {
    train_and_save(method, train, config, seed, out).map(|(_, card)| card)
}

/// [`train_baseline`], also returning the trained model (tests compare it with the reload).
pub(crate) fn train_and_save(
    method: &str,
    train: &[SequenceData],
    config: Option<&serde_json::Value>,
    seed: u64,
    out: &Path,
) -> Result<(Baseline, ModelCard), MethodError> {
    let start = Instant::now();
    let kind = kind(method).ok_or_else(|| MethodError::UnknownMethod(method.to_string()))?;
    if train.is_empty() {
        return Err(MethodError::NoTrainingData {
            method: method.to_string(),
        });
    }
    let mut by_capture: BTreeMap<Capture, Vec<&SequenceData>> = BTreeMap::new();
    for seq in train {
        check_training_sequence(method, seq)?;
        by_capture.entry(seq.meta.capture).or_default().push(seq);
    }
    let mut parts: BTreeMap<Capture, Box<dyn CapturePart>> = BTreeMap::new();
    let mut params = serde_json::Map::new();
    // Saving is deferred until every capture trained, so a failure leaves no partial model.
    let mut saves: Vec<Box<dyn FnOnce() -> Result<(), MethodError>>> = Vec::new();
    let effective_config = match kind {
        Kind::Average(posture) => {
            let cfg: AverageConfig = parse_config(method, config)?;
            cfg.validate(method)?;
            for (&capture, seqs) in &by_capture {
                let (part, artifact, p) = average::train(posture, capture, seqs, &cfg)?;
                params.insert(capture.name().into(), p);
                parts.insert(capture, Box::new(part));
                let (json, _) = artifact_paths(out, capture);
                saves.push(Box::new(move || store::write_json(&json, &artifact)));
            }
            serde_json::to_value(&cfg)
        }
        Kind::Graph(quant) => {
            let cfg: GraphConfig = parse_config(method, config)?;
            cfg.validate(method)?;
            let mut trained = Vec::new();
            for (&capture, seqs) in &by_capture {
                let (part, p) = motiongraph::train(quant, capture, seqs, &cfg, seed)?;
                params.insert(capture.name().into(), p);
                trained.push((capture, std::sync::Arc::new(part)));
            }
            for (capture, part) in trained {
                let (json, bin) = artifact_paths(out, capture);
                let saved = part.clone();
                saves.push(Box::new(move || saved.save(&json, &bin, capture)));
                parts.insert(capture, Box::new(ArcPart(part)));
            }
            serde_json::to_value(&cfg)
        }
    }
    .map_err(|e| MethodError::config(method, e.to_string()))?;
    let training_seconds = start.elapsed().as_secs_f64();

    std::fs::create_dir_all(out).map_err(|e| MethodError::io(out, e))?;
    for save in saves {
        save()?;
    }
    // Artifacts of a capture this model was not trained on (left by an earlier run) would be
    // misleading beside the new card.
    for capture in Capture::ALL {
        if !by_capture.contains_key(&capture) {
            let (json, bin) = artifact_paths(out, capture);
            for p in [json, bin] {
                if p.exists() {
                    std::fs::remove_file(&p).map_err(|e| MethodError::io(&p, e))?;
                }
            }
        }
    }
    let card = ModelCard {
        method: method.to_string(),
        tool_version: you2me_core::TOOL_VERSION.to_string(),
        config: effective_config,
        train_sequences: train
            .iter()
            .map(|s| (s.meta.capture, s.meta.sequence.clone()))
            .collect(),
        parameters: serde_json::json!({ "seed": seed, "captures": params }),
        training_seconds,
    };
    store::write_json(&out.join(MODEL_CARD_FILE), &card)?;
    Ok((
        Baseline {
            name: method.to_string(),
            dir: out.to_path_buf(),
            parts,
        },
        card,
    ))
}

/// Lets a trained motion graph be saved from a closure and kept as the in-memory model.
struct ArcPart(std::sync::Arc<motiongraph::GraphPart>);

impl CapturePart for ArcPart {
    fn predict(&self, seq: &SequenceData) -> Result<Vec<PersonCentricPose>, MethodError> {
        self.0.predict(seq)
    }
}

/// Read `dir/model.json` and the card's per-capture models.
pub fn load_baseline(dir: &Path) -> Result<Box<dyn Method>, MethodError> {
    let card_path = dir.join(MODEL_CARD_FILE);
    let card = read_card(dir)?;
    let kind = kind(&card.method).ok_or_else(|| {
        MethodError::artifact(
            &card_path,
            format!(
                "method {:?} is not one of the baselines ({})",
                card.method,
                BASELINES.join(", ")
            ),
        )
    })?;
    let mut captures: Vec<Capture> = card.train_sequences.iter().map(|(c, _)| *c).collect();
    captures.sort();
    captures.dedup();
    if captures.is_empty() {
        return Err(MethodError::artifact(
            &card_path,
            "the card lists no training sequences",
        ));
    }
    let mut parts: BTreeMap<Capture, Box<dyn CapturePart>> = BTreeMap::new();
    for capture in captures {
        let (json, bin) = artifact_paths(dir, capture);
        let part: Box<dyn CapturePart> = match kind {
            Kind::Average(posture) => Box::new(average::load(&json, posture, capture)?),
            Kind::Graph(quant) => {
                Box::new(motiongraph::GraphPart::load(&json, &bin, quant, capture)?)
            }
        };
        parts.insert(capture, part);
    }
    Ok(Box::new(Baseline {
        name: card.method,
        dir: dir.to_path_buf(),
        parts,
    }))
}

/// Read a model folder's card alone (for reports and `eval` provenance).
pub fn read_card(dir: &Path) -> Result<ModelCard, MethodError> {
    store::read_json(&dir.join(MODEL_CARD_FILE))
}
