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

pub mod clean;
pub mod error;
mod fallback;
mod geometry;
pub mod metrics;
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
use you2me_core::{Activity, Capture, Pose};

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
    pub released: Vec<Pose>,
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

/// Predictions of one sequence, one pose per ground-truth frame, in `frame`'s coordinates.
/// NaN marks a frame the method did not predict: the `clean` protocol charges it as the
/// fallback pose ([`EvalOptions::fallback`]), the `you2me` protocol lets it poison the totals
/// as the original script does.
#[derive(Debug, Clone, PartialEq)]
pub struct SequencePrediction {
    pub sequence: String,
    pub capture: Capture,
    pub frame: PredictionFrame,
    pub poses: Vec<Pose>,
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
    pub fallback: BTreeMap<Capture, Pose>,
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
    let joints = |what: &'static str, poses: &[Pose]| -> Result<(), EvalError> {
        match poses.iter().position(|p| p.len() != expected) {
            Some(f) => Err(EvalError::JointCount {
                capture: capture.clone(),
                sequence: sequence.clone(),
                frame: f + 1,
                what,
                got: poses[f].len(),
                expected,
            }),
            None => Ok(()),
        }
    };
    joints("ground truth", &gt.released)?;
    joints("prediction", &pred.poses)?;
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
        frame: pred.frame,
    })
}

/// One sequence scored by [`score_sequence`] or a [`SequenceScorer`]: what [`summarise`]
/// needs, without the poses, so a caller can score sequence after sequence and keep only
/// these (the per-frame, per-joint errors for the table, possibly spilled to disk, and the
/// sequence's numbers).
#[derive(Debug, Clone)]
pub struct ScoredSequence {
    pub capture: Capture,
    pub sequence: String,
    pub activity: Activity,
    pub protocol: Protocol,
    score: SequenceScore,
    errors: ErrorValues,
}

// one per sequence being scored, never in a large collection: the size gap costs nothing
#[allow(clippy::large_enum_variant)]
enum ProtocolScorer {
    You2Me(you2me::Scorer),
    Clean(clean::Scorer),
}

/// Where a [`SequenceScorer`] puts the per-frame errors.
enum ErrorSink {
    Memory(Vec<f64>),
    /// Appended block by block; `offset` is the index of the sequence's first value.
    Spill {
        spill: std::sync::Arc<ErrorSpill>,
        offset: Option<u64>,
        block: Vec<f64>,
    },
}

/// Scores one sequence block by block, in frame order, so that a caller streaming a long
/// sequence holds one block of poses, not the sequence. Both protocols need the ground-truth
/// shoulder widths of the whole sequence first ([`ShoulderWidths`], one pass over the ground
/// truth): the clean protocol for its scale, the `you2me` protocol for the size of a
/// person-centric prediction.
pub struct SequenceScorer {
    capture: Capture,
    /// The released size of a person-centric prediction under `you2me`.
    size: f64,
    sequence: String,
    activity: Activity,
    protocol: Protocol,
    joints: usize,
    /// Frames pushed so far.
    frames: usize,
    inner: ProtocolScorer,
    sink: ErrorSink,
}

impl SequenceScorer {
    /// `fallback`: the person-centric pose a missing prediction is scored as (`clean`);
    /// `spill`: park the per-frame errors there instead of in memory.
    pub fn new(
        capture: Capture,
        sequence: &str,
        activity: Activity,
        protocol: Protocol,
        widths: &ShoulderWidths,
        fallback: Option<&[[f64; 3]]>,
        spill: Option<std::sync::Arc<ErrorSpill>>,
    ) -> Result<SequenceScorer, EvalError> {
        let inner = match protocol {
            Protocol::You2Me => ProtocolScorer::You2Me(you2me::Scorer::new(capture)),
            Protocol::Clean => {
                let scorer = clean::Scorer::new(capture, widths, fallback).map_err(|why| {
                    EvalError::Degenerate {
                        capture: capture.name().into(),
                        sequence: sequence.into(),
                        why,
                    }
                })?;
                ProtocolScorer::Clean(scorer)
            }
        };
        Ok(SequenceScorer {
            capture,
            size: widths.person_centric_size(),
            sequence: sequence.to_string(),
            activity,
            protocol,
            joints: capture.joint_set().len(),
            frames: 0,
            inner,
            sink: match spill {
                None => ErrorSink::Memory(Vec::new()),
                Some(spill) => ErrorSink::Spill {
                    spill,
                    offset: None,
                    block: Vec::new(),
                },
            },
        })
    }

    fn joint_count(&self, frame: usize, what: &'static str, got: usize) -> EvalError {
        EvalError::JointCount {
            capture: self.capture.name().into(),
            sequence: self.sequence.clone(),
            frame,
            what,
            got,
            expected: self.joints,
        }
    }

    /// Score the next frames: ground truth, its confidence (where the capture has one) and
    /// the prediction in `frame`'s coordinates, one of each per frame.
    pub fn push(
        &mut self,
        gt: &[Pose],
        confidence: Option<&[Vec<f64>]>,
        pred: &[Pose],
        frame: PredictionFrame,
    ) -> Result<(), EvalError> {
        let first = self.frames;
        if pred.len() != gt.len() {
            return Err(EvalError::FrameCount {
                capture: self.capture.name().into(),
                sequence: self.sequence.clone(),
                predicted: first + pred.len(),
                ground_truth: first + gt.len(),
            });
        }
        if let Some(c) = confidence {
            if c.len() != gt.len() {
                return Err(EvalError::ConfidenceFrames {
                    capture: self.capture.name().into(),
                    sequence: self.sequence.clone(),
                    got: first + c.len(),
                    expected: first + gt.len(),
                });
            }
        }
        for f in 0..gt.len() {
            let frame = first + f + 1;
            if gt[f].len() != self.joints {
                return Err(self.joint_count(frame, "ground truth", gt[f].len()));
            }
            if pred[f].len() != self.joints {
                return Err(self.joint_count(frame, "prediction", pred[f].len()));
            }
            if let Some(c) = confidence {
                if c[f].len() != self.joints {
                    return Err(self.joint_count(frame, "confidence", c[f].len()));
                }
            }
        }
        let out = match &mut self.sink {
            ErrorSink::Memory(v) => v,
            ErrorSink::Spill { block, .. } => {
                block.clear();
                block
            }
        };
        for f in 0..gt.len() {
            match &mut self.inner {
                ProtocolScorer::You2Me(s) => match frame {
                    PredictionFrame::Capture => s.push(&gt[f], &pred[f], out),
                    PredictionFrame::PersonCentric => {
                        // The original script scores predictions in its canonical frame
                        // (SpineMid at the origin, shoulders along z, hands at -x), which is
                        // where this puts a person-centric pose.
                        s.push(
                            &gt[f],
                            &person_centric_to_released(self.capture, &pred[f], self.size),
                            out,
                        )
                    }
                },
                ProtocolScorer::Clean(s) => s
                    .push(
                        &gt[f],
                        confidence.map(|c| c[f].as_slice()),
                        &pred[f],
                        frame,
                        out,
                    )
                    .map_err(|why| EvalError::Degenerate {
                        capture: self.capture.name().into(),
                        sequence: self.sequence.clone(),
                        why,
                    })?,
            }
        }
        let joints = self.joints;
        if let ErrorSink::Spill {
            spill,
            offset,
            block,
        } = &mut self.sink
        {
            let appended = spill.append(block).and_then(|at| {
                match offset.map(|o| o + (first * joints) as u64) {
                    None => {
                        *offset = Some(at);
                        Ok(())
                    }
                    Some(o) if o == at => Ok(()),
                    Some(_) => Err(std::io::Error::other(
                        "another sequence wrote to the spill in between",
                    )),
                }
            });
            if let Err(e) = appended {
                return Err(self.spill_error(e));
            }
        }
        self.frames += gt.len();
        Ok(())
    }

    fn spill_error(&self, e: std::io::Error) -> EvalError {
        EvalError::Degenerate {
            capture: self.capture.name().into(),
            sequence: self.sequence.clone(),
            why: format!("cannot park the per-frame errors in a temporary file: {e}"),
        }
    }

    /// The sequence's numbers and errors; an error for a sequence of no frames, or when the
    /// protocol cannot scale it.
    pub fn finish(self) -> Result<ScoredSequence, EvalError> {
        let degenerate = |why: String| EvalError::Degenerate {
            capture: self.capture.name().into(),
            sequence: self.sequence.clone(),
            why,
        };
        if self.frames == 0 {
            return Err(EvalError::EmptySequence {
                capture: self.capture.name().into(),
                sequence: self.sequence.clone(),
            });
        }
        let (score, scale) = match self.inner {
            ProtocolScorer::You2Me(s) => {
                let r = s.scale().map_err(degenerate)?;
                (s.finish().map_err(degenerate)?, r)
            }
            ProtocolScorer::Clean(s) => (s.finish(), 1.0),
        };
        let len = self.frames * self.joints;
        let errors = match self.sink {
            ErrorSink::Memory(mut v) => {
                if scale != 1.0 {
                    for e in &mut v {
                        *e *= scale;
                    }
                }
                ErrorValues::Memory(v)
            }
            ErrorSink::Spill { spill, offset, .. } => ErrorValues::Spilled {
                spill,
                offset: offset.unwrap_or(0),
                len,
                scale,
            },
        };
        Ok(ScoredSequence {
            capture: self.capture,
            sequence: self.sequence,
            activity: self.activity,
            protocol: self.protocol,
            score,
            errors,
        })
    }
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
    let fallback = opts.fallback.get(&gt.capture).map(Vec::as_slice);
    let mut scorer = SequenceScorer::new(
        gt.capture,
        &gt.sequence,
        gt.activity,
        protocol,
        &widths,
        fallback,
        None,
    )?;
    scorer.push(pair.gt, pair.confidence, pair.pred, pair.frame)?;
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

/// The metrics and the error table of sequences scored one by one with [`score_sequence`]
/// (in any order; each (capture, name) once, all with `opts.protocol`).
pub fn summarise(
    method: &str,
    mut scored: Vec<ScoredSequence>,
    opts: &EvalOptions,
) -> Result<Evaluation, EvalError> {
    if scored.is_empty() {
        return Err(EvalError::NoSequences);
    }
    scored.sort_by(|a, b| (a.capture, &a.sequence).cmp(&(b.capture, &b.sequence)));
    for w in scored.windows(2) {
        if (w[0].capture, &w[0].sequence) == (w[1].capture, &w[1].sequence) {
            return Err(EvalError::DuplicateGroundTruth {
                capture: w[1].capture.name().into(),
                sequence: w[1].sequence.clone(),
            });
        }
    }
    if let Some(s) = scored.iter().find(|s| s.protocol != opts.protocol) {
        return Err(EvalError::Degenerate {
            capture: s.capture.name().into(),
            sequence: s.sequence.clone(),
            why: format!(
                "scored with protocol {}, summarised as {}",
                s.protocol, opts.protocol
            ),
        });
    }
    let mut captures = BTreeMap::new();
    for capture in Capture::ALL {
        let members: Vec<&ScoredSequence> =
            scored.iter().filter(|s| s.capture == capture).collect();
        captures.insert(
            capture.name().to_string(),
            capture_metrics(capture, &members, opts),
        );
    }
    let table = FrameErrors {
        method: method.to_string(),
        protocol: opts.protocol,
        sequences: scored
            .into_iter()
            .map(|s| SequenceErrors {
                capture: s.capture,
                joints: s.capture.joint_set().len(),
                sequence: s.sequence,
                activity: s.activity,
                errors_cm: s.errors,
            })
            .collect(),
    };
    let metrics = Metrics {
        method: method.to_string(),
        protocol: opts.protocol.name().to_string(),
        captures,
        provenance: Provenance {
            tool_version: you2me_core::TOOL_VERSION.to_string(),
            data_hash: String::new(),
            split: opts.split_name.clone(),
            bootstrap_seed: opts.seed,
            bootstrap_resamples: opts.bootstrap_resamples,
            model: None,
            ot_source: None,
        },
    };
    Ok(Evaluation { metrics, table })
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// Predicted frames / scored frames (`None` when nothing was scored).
fn coverage(predicted: u64, frames: u64) -> Option<f64> {
    (frames > 0).then(|| predicted as f64 / frames as f64)
}

fn sequence_metrics(s: &SequenceScore) -> GroupMetrics {
    GroupMetrics {
        upper_cm: s.upper,
        lower_cm: s.lower,
        all_cm: s.all,
        frames: s.frames,
        coverage: coverage(s.predicted, s.frames),
        upper_ci: None,
        lower_ci: None,
        all_ci: None,
        mpjpe_cm: finite(s.mpjpe),
        pa_mpjpe_cm: finite(s.pa_mpjpe),
        accel_cm: finite(s.accel),
        excluded: s.excluded,
        mpjpe_ci: None,
        pa_mpjpe_ci: None,
        accel_ci: None,
        sequences: None,
    }
}

/// Frame-weighted group numbers with bootstrap intervals. `group` names the random stream.
fn group_metrics(
    capture: Capture,
    group: &str,
    members: &[&SequenceScore],
    opts: &EvalOptions,
) -> GroupMetrics {
    let clean = opts.protocol == Protocol::Clean;
    let values: Vec<[f64; 6]> = members.iter().map(|s| s.values()).collect();
    let weights: Vec<f64> = members.iter().map(|s| s.frames as f64).collect();
    let mean = |k: usize| {
        let v: Vec<f64> = values.iter().map(|r| r[k]).collect();
        stats::weighted_mean(&v, &weights, clean)
    };
    let seed = stats::group_seed(opts.seed, &format!("{}/{}/{group}", opts.protocol, capture));
    let ci = stats::bootstrap_means(&values, &weights, clean, opts.bootstrap_resamples, seed);
    let extra = |k: usize| if clean { finite(mean(k)) } else { None };
    let extra_ci = |k: usize| if clean { ci[k] } else { None };
    GroupMetrics {
        upper_cm: mean(0),
        lower_cm: mean(1),
        all_cm: mean(2),
        frames: members.iter().map(|s| s.frames).sum(),
        coverage: coverage(
            members.iter().map(|s| s.predicted).sum(),
            members.iter().map(|s| s.frames).sum(),
        ),
        upper_ci: ci[0],
        lower_ci: ci[1],
        all_ci: ci[2],
        mpjpe_cm: extra(3),
        pa_mpjpe_cm: extra(4),
        accel_cm: extra(5),
        excluded: members.iter().map(|s| s.excluded).sum(),
        mpjpe_ci: extra_ci(3),
        pa_mpjpe_ci: extra_ci(4),
        accel_ci: extra_ci(5),
        sequences: Some(members.len() as u64),
    }
}

fn capture_metrics(
    capture: Capture,
    members: &[&ScoredSequence],
    opts: &EvalOptions,
) -> CaptureMetrics {
    if members.is_empty() {
        return CaptureMetrics::default();
    }
    let clean = opts.protocol == Protocol::Clean;
    let all: Vec<&SequenceScore> = members.iter().map(|s| &s.score).collect();
    let mut per_activity = BTreeMap::new();
    for activity in Activity::ALL {
        let group: Vec<&SequenceScore> = members
            .iter()
            .filter(|s| s.activity == activity)
            .map(|s| &s.score)
            .collect();
        if !group.is_empty() {
            let name = format!("activity/{}", activity.key());
            per_activity.insert(
                activity.key().to_string(),
                group_metrics(capture, &name, &group, opts),
            );
        }
    }
    let names = capture.joint_set().names();
    let mut per_joint = BTreeMap::new();
    for (j, name) in names.iter().enumerate() {
        let v: Vec<f64> = all.iter().map(|s| s.per_joint[j]).collect();
        let w: Vec<f64> = all.iter().map(|s| s.per_joint_weight[j]).collect();
        let m = stats::weighted_mean(&v, &w, clean);
        // `clean` leaves out joints without any valid frame (and the origin joint).
        if !clean || m.is_finite() {
            per_joint.insert(name.to_string(), m);
        }
    }
    CaptureMetrics {
        overall: Some(group_metrics(capture, "overall", &all, opts)),
        per_activity,
        per_sequence: members
            .iter()
            .map(|s| (s.sequence.clone(), sequence_metrics(&s.score)))
            .collect(),
        per_joint,
        sequence_activity: members
            .iter()
            .map(|s| (s.sequence.clone(), s.activity.key().to_string()))
            .collect(),
    }
}

#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_frames;
