//! Typed errors of the evaluation. Each message names the sequence (and frame, 1-based) or
//! the file at fault, so a user can go straight to the bad input.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("no sequences to evaluate (the ground truth list is empty)")]
    NoSequences,
    #[error("unknown protocol {0:?}: expected `you2me` or `clean`")]
    UnknownProtocol(String),
    #[error("{capture}/{sequence}: ground truth given twice")]
    DuplicateGroundTruth { capture: String, sequence: String },
    #[error("{capture}/{sequence}: predicted twice")]
    DuplicatePrediction { capture: String, sequence: String },
    #[error("{capture}/{sequence}: no prediction for this sequence")]
    MissingPrediction { capture: String, sequence: String },
    #[error("{capture}/{sequence}: prediction for a sequence without ground truth")]
    UnknownSequence { capture: String, sequence: String },
    #[error("{capture}/{sequence}: the sequence has no frames")]
    EmptySequence { capture: String, sequence: String },
    #[error("{capture}/{sequence}: the prediction has {predicted} frames, the ground truth {ground_truth}")]
    FrameCount {
        capture: String,
        sequence: String,
        predicted: usize,
        ground_truth: usize,
    },
    #[error("{capture}/{sequence} frame {frame}: the {what} has {got} joints, {capture} expects {expected}")]
    JointCount {
        capture: String,
        sequence: String,
        frame: usize,
        what: &'static str,
        got: usize,
        expected: usize,
    },
    #[error("{capture}/{sequence}: the confidence has {got} frames, the ground truth {expected}")]
    ConfidenceFrames {
        capture: String,
        sequence: String,
        got: usize,
        expected: usize,
    },
    /// The protocol cannot define its scale (or another per-sequence quantity).
    #[error("{capture}/{sequence}: {why}")]
    Degenerate {
        capture: String,
        sequence: String,
        why: String,
    },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: invalid metrics JSON: {source}")]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    #[error("{path}: invalid split file: {message}")]
    Split { path: PathBuf, message: String },
    #[error("{path}: writing Parquet failed: {message}")]
    Parquet { path: PathBuf, message: String },
    #[error(transparent)]
    Core(#[from] you2me_core::CoreError),
}

impl EvalError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        EvalError::Io {
            path: path.into(),
            source,
        }
    }
}
