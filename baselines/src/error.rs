//! The one error type of every method. Each variant names what it is about: the file, the
//! sequence and frame, or the configuration key, so a user can act on the message alone.

use std::path::PathBuf;
use you2me_core::{Capture, CoreError};

#[derive(Debug, thiserror::Error)]
pub enum MethodError {
    #[error("unknown method {0:?}; the baselines are {methods}", methods = crate::BASELINES.join(", "))]
    UnknownMethod(String),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: invalid JSON: {source}")]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    /// A model file exists but is not what this version of the tool wrote.
    #[error("{path}: {message}")]
    Artifact { path: PathBuf, message: String },
    #[error("invalid config for {method}: {message}")]
    Config { method: String, message: String },
    #[error("cannot train {method}: no training sequences were given")]
    NoTrainingData { method: String },
    /// The training data cannot produce this model (no frames, no sitting frames, ...).
    #[error("cannot train {method} on {capture}: {message}")]
    Training {
        method: String,
        capture: Capture,
        message: String,
    },
    #[error("sequence {sequence}: {message}")]
    Sequence { sequence: String, message: String },
    /// Frames are 1-based, as in the release (`imxx{N}.jpg`).
    #[error("sequence {sequence}, frame {frame}: {message}")]
    Frame {
        sequence: String,
        frame: usize,
        message: String,
    },
    #[error("model in {dir} has no {capture} part (it was trained without {capture} sequences); train it on data that includes {capture} sequences")]
    MissingCapture { dir: PathBuf, capture: Capture },
    /// An external prediction file is missing or malformed.
    #[error("{path}: {message}")]
    Prediction { path: PathBuf, message: String },
    /// Invalid input to [`crate::kmeans::kmeans`] (no rows, ragged rows, non-finite values).
    #[error("k-means: {0}")]
    KMeans(String),
    #[error(transparent)]
    Core(#[from] CoreError),
}

impl MethodError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        MethodError::Io {
            path: path.into(),
            source,
        }
    }
    pub(crate) fn artifact(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        MethodError::Artifact {
            path: path.into(),
            message: message.into(),
        }
    }
    pub(crate) fn config(method: &str, message: impl Into<String>) -> Self {
        MethodError::Config {
            method: method.to_string(),
            message: message.into(),
        }
    }
    pub(crate) fn training(method: &str, capture: Capture, message: impl Into<String>) -> Self {
        MethodError::Training {
            method: method.to_string(),
            capture,
            message: message.into(),
        }
    }
    pub(crate) fn frame(sequence: &str, frame_index0: usize, message: impl Into<String>) -> Self {
        MethodError::Frame {
            sequence: sequence.to_string(),
            frame: frame_index0 + 1,
            message: message.into(),
        }
    }
    pub(crate) fn sequence(sequence: &str, message: impl Into<String>) -> Self {
        MethodError::Sequence {
            sequence: sequence.to_string(),
            message: message.into(),
        }
    }
    pub(crate) fn prediction(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        MethodError::Prediction {
            path: path.into(),
            message: message.into(),
        }
    }
}
