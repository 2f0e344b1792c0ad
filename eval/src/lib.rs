//! Scoring of camera-wearer pose predictions for you2me-bench.
//!
//! Given the released ground truth of some sequences and one method's predictions in the
//! same (released) convention, [`evaluate`] computes, per capture (`kinect`, `panoptic`):
//! upper / lower / all errors in cm per sequence, per activity and overall, per-joint errors,
//! sequence-level bootstrap 95 % intervals, and the per-frame per-joint error table.
//! [`Evaluation::write`] stores them as `metrics.json` (schema in [`metrics`], INTERFACE.md)
//! and `errors.parquet`. [`paired_test`] compares two methods' `metrics.json`. A caller that
//! cannot hold every sequence at once scores them one by one with [`score_sequence`] and
//! hands the [`ScoredSequence`]s (no poses, only the errors) to [`summarise`], which gives
//! the same result as [`evaluate`].
//!
//! Two protocols ([`Protocol`]):
//! * `you2me`: the original `calc_error.m` / `trans_pose.m`, reproduced with its quirks for
//!   Kinect and as its documented analogue for Panoptic ([`you2me`] module docs), so that
//!   numbers are comparable with the paper's Table 1;
//! * `clean`: the paper's stated protocol done carefully, plus MPJPE, PA-MPJPE and the
//!   acceleration error ([`clean`] module docs).
//!
//! Groups (activity, capture) are frame-weighted means of their sequences' numbers in both
//! protocols, which is what the bootstrap resamples. Train/test splits live in [`split`].
//!
//! It must never depend on a method crate: it scores poses, whoever predicted them.

pub mod clean;
pub mod error;
mod fallback;
mod geometry;
pub mod metrics;
mod prediction;
mod score;
pub mod spill;
pub mod split;
pub mod stats;
pub mod table;
pub mod you2me;

pub use clean::ShoulderWidths;
pub use error::EvalError;
pub use fallback::FallbackPose;
pub use metrics::{CaptureMetrics, GroupMetrics, Interval, Metrics, Provenance};
pub use prediction::{PredictedPose, PredictedPoses};
pub use spill::{ErrorSpill, ErrorValues};
pub use split::{builtin_split, load_split, Split, BUILTIN_SPLITS, DEFAULT_SPLIT};
pub use stats::{
    interaction_test, paired_test, runs_test, InteractionTest, PairedTest, Part, RunsTest,
};
pub use table::{FrameErrors, SequenceErrors};

use rayon::prelude::*;
use score::{PairInput, SequenceScore};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use you2me_core::format::SequenceData;
use you2me_core::frame::person_centric_to_released;
use you2me_core::{Activity, Capture, PersonCentricPose, ReleasedPose};

mod scorer;
mod summary;
pub use scorer::*;
pub use summary::*;

/// A scoring protocol.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
pub enum Protocol {
    /// The original script, bug for bug.
    #[default]
    #[serde(rename = "you2me")]
    You2Me,
    #[serde(rename = "clean")]
    Clean,
}

impl Protocol {
    pub const ALL: [Protocol; 2] = [Protocol::You2Me, Protocol::Clean];
    pub fn name(self) -> &'static str {
        match self {
            Protocol::You2Me => "you2me",
            Protocol::Clean => "clean",
        }
    }
    pub fn parse(s: &str) -> Option<Protocol> {
        Protocol::ALL.into_iter().find(|p| p.name() == s)
    }
}

impl std::str::FromStr for Protocol {
    type Err = EvalError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Protocol::parse(s).ok_or_else(|| EvalError::UnknownProtocol(s.to_string()))
    }
}

impl std::fmt::Display for Protocol {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Ground truth of one sequence: the wearer as released.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundTruth {
    pub sequence: String,
    pub capture: Capture,
    pub activity: Activity,
    /// Released wearer poses, NaN where the release had no number.
    pub released: Vec<ReleasedPose>,
    /// Per-frame per-joint confidence (Panoptic; < 0 = invalid). Only `clean` uses it.
    pub confidence: Option<Vec<Vec<f64>>>,
}

impl GroundTruth {
    pub fn from_sequence(d: &SequenceData) -> Self {
        GroundTruth {
            sequence: d.meta.sequence.clone(),
            capture: d.meta.capture,
            activity: d.meta.activity,
            released: d.wearer_released.clone(),
            confidence: d.wearer_confidence.clone(),
        }
    }
}

/// The coordinates a prediction is given in.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
pub enum PredictionFrame {
    /// The capture's released convention: Kinect units and axes as released; Panoptic cm,
    /// y down (what the original `sample.py` writes).
    #[default]
    #[serde(rename = "capture")]
    Capture,
    /// The paper's person-centric frame, in the frame and units of the
    /// `/wearer/pose_person_centric` topic: origin at the chest stand-in, axes (forward, left,
    /// up), unit the ground-truth wearer's shoulder width of that frame (what every method of
    /// this project predicts). See `you2me_core::frame`.
    #[serde(rename = "person-centric")]
    PersonCentric,
}

impl PredictionFrame {
    pub const ALL: [PredictionFrame; 2] =
        [PredictionFrame::Capture, PredictionFrame::PersonCentric];
    pub fn name(self) -> &'static str {
        match self {
            PredictionFrame::Capture => "capture",
            PredictionFrame::PersonCentric => "person-centric",
        }
    }
    pub fn parse(s: &str) -> Option<PredictionFrame> {
        PredictionFrame::ALL.into_iter().find(|p| p.name() == s)
    }
}

/// Predictions of one sequence, one pose per ground-truth frame.
/// NaN marks a frame the method did not predict: the `clean` protocol charges it as the
/// fallback pose ([`EvalOptions::fallback`]), the `you2me` protocol lets it poison the totals
/// as the original script does.
#[derive(Debug, Clone, PartialEq)]
pub struct SequencePrediction {
    pub sequence: String,
    pub capture: Capture,
    pub poses: PredictedPoses,
}

#[derive(Debug, Clone, PartialEq)]
pub struct EvalOptions {
    pub protocol: Protocol,
    /// Bootstrap resamples per interval; 0 disables the intervals.
    pub bootstrap_resamples: u32,
    pub seed: u64,
    /// Recorded in the provenance.
    pub split_name: String,
    /// Per capture, the person-centric pose a missing prediction is scored as by the `clean`
    /// protocol: the mean wearer pose of the training split ([`FallbackPose`]). Without one, a
    /// missing prediction is an error under `clean`.
    pub fallback: BTreeMap<Capture, PersonCentricPose>,
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions {
            protocol: Protocol::You2Me,
            bootstrap_resamples: 2000,
            seed: 0,
            split_name: DEFAULT_SPLIT.to_string(),
            fallback: BTreeMap::new(),
        }
    }
}

/// The result of [`evaluate`].
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    pub metrics: Metrics,
    /// Per-frame per-joint errors.
    pub table: FrameErrors,
}

impl Evaluation {
    /// Write `dir/metrics.json` and `dir/errors.parquet`, each through a temporary file
    /// renamed into place (creating `dir`).
    pub fn write(&self, dir: &Path) -> Result<(), EvalError> {
        std::fs::create_dir_all(dir).map_err(|e| EvalError::io(dir, e))?;
        self.table.write_parquet(&dir.join("errors.parquet"))?;
        you2me_core::atomic::write_json(&dir.join("metrics.json"), &self.metrics)?;
        Ok(())
    }
}

/// Read a `metrics.json`.
pub fn load_metrics(path: impl AsRef<Path>) -> Result<Metrics, EvalError> {
    let path = path.as_ref();
    let text = std::fs::read(path).map_err(|e| EvalError::io(path, e))?;
    serde_json::from_slice(&text).map_err(|e| EvalError::Json {
        path: path.to_path_buf(),
        source: e,
    })
}

fn check_pair<'a>(
    gt: &'a GroundTruth,
    pred: &'a SequencePrediction,
) -> Result<PairInput<'a>, EvalError> {
    let capture = gt.capture.name().to_string();
    let sequence = gt.sequence.clone();
    let n = gt.released.len();
    if n == 0 {
        return Err(EvalError::EmptySequence { capture, sequence });
    }
    if pred.poses.len() != n {
        return Err(EvalError::FrameCount {
            capture,
            sequence,
            predicted: pred.poses.len(),
            ground_truth: n,
        });
    }
    let expected = gt.capture.joint_set().len();
    let joints = |what: &'static str, counts: &mut dyn Iterator<Item = usize>| match counts
        .enumerate()
        .find(|&(_, got)| got != expected)
    {
        Some((f, got)) => Err(EvalError::JointCount {
            capture: capture.clone(),
            sequence: sequence.clone(),
            frame: f + 1,
            what,
            got,
            expected,
        }),
        None => Ok(()),
    };
    joints("ground truth", &mut gt.released.iter().map(|p| p.len()))?;
    joints(
        "prediction",
        &mut (0..n).map(|f| pred.poses.get(f).points().len()),
    )?;
    if let Some(c) = &gt.confidence {
        if c.len() != n {
            return Err(EvalError::ConfidenceFrames {
                capture,
                sequence,
                got: c.len(),
                expected: n,
            });
        }
        if let Some(f) = c.iter().position(|v| v.len() != expected) {
            return Err(EvalError::JointCount {
                capture,
                sequence,
                frame: f + 1,
                what: "confidence",
                got: c[f].len(),
                expected,
            });
        }
    }
    Ok(PairInput {
        gt: &gt.released,
        confidence: gt.confidence.as_deref(),
        pred: &pred.poses,
    })
}

/// Score one sequence's prediction against its ground truth (the same capture, name and frame
/// count, or an error naming the sequence) under `opts.protocol`.
pub fn score_sequence(
    gt: &GroundTruth,
    pred: &SequencePrediction,
    opts: &EvalOptions,
) -> Result<ScoredSequence, EvalError> {
    if (gt.capture, gt.sequence.as_str()) != (pred.capture, pred.sequence.as_str()) {
        return Err(EvalError::UnknownSequence {
            capture: pred.capture.name().into(),
            sequence: pred.sequence.clone(),
        });
    }
    score_checked(gt, &check_pair(gt, pred)?, opts)
}

/// [`score_sequence`] of a pair [`check_pair`] has accepted: the whole sequence as one block.
fn score_checked(
    gt: &GroundTruth,
    pair: &PairInput<'_>,
    opts: &EvalOptions,
) -> Result<ScoredSequence, EvalError> {
    let protocol = opts.protocol;
    let mut widths = ShoulderWidths::default();
    widths.push(gt.capture, pair.gt, pair.confidence);
    let fallback = opts.fallback.get(&gt.capture);
    let mut scorer = SequenceScorer::new(
        gt.capture,
        &gt.sequence,
        gt.activity,
        protocol,
        &widths,
        fallback,
        None,
    )?;
    scorer.push(pair.gt, pair.confidence, pair.pred)?;
    scorer.finish()
}

/// Score one method on the given sequences.
///
/// Every ground-truth sequence needs exactly one prediction with the same (capture, name)
/// and frame count, and every prediction a ground truth; anything else is an error naming
/// the sequence. Sequences are scored in parallel; the output does not depend on the order
/// of the inputs or on the thread count.
pub fn evaluate(
    method: &str,
    gt: &[GroundTruth],
    preds: &[SequencePrediction],
    opts: &EvalOptions,
) -> Result<Evaluation, EvalError> {
    if gt.is_empty() {
        return Err(EvalError::NoSequences);
    }
    let key = |c: Capture, s: &str| (c, s.to_string());
    let mut gt_by: BTreeMap<(Capture, String), &GroundTruth> = BTreeMap::new();
    for g in gt {
        if gt_by.insert(key(g.capture, &g.sequence), g).is_some() {
            return Err(EvalError::DuplicateGroundTruth {
                capture: g.capture.name().into(),
                sequence: g.sequence.clone(),
            });
        }
    }
    let mut pred_by: HashMap<(Capture, String), &SequencePrediction> = HashMap::new();
    for p in preds {
        let k = key(p.capture, &p.sequence);
        if !gt_by.contains_key(&k) {
            return Err(EvalError::UnknownSequence {
                capture: p.capture.name().into(),
                sequence: p.sequence.clone(),
            });
        }
        if pred_by.insert(k, p).is_some() {
            return Err(EvalError::DuplicatePrediction {
                capture: p.capture.name().into(),
                sequence: p.sequence.clone(),
            });
        }
    }
    // (capture, name) order: deterministic output.
    let mut pairs = Vec::with_capacity(gt_by.len());
    for (k, g) in &gt_by {
        let p = pred_by.get(k).ok_or_else(|| EvalError::MissingPrediction {
            capture: g.capture.name().into(),
            sequence: g.sequence.clone(),
        })?;
        pairs.push((*g, check_pair(g, p)?));
    }
    let scored: Vec<ScoredSequence> = pairs
        .par_iter()
        .map(|(g, pair)| score_checked(g, pair, opts))
        .collect::<Result<_, _>>()?;
    summarise(method, scored, opts)
}

#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_frames;
