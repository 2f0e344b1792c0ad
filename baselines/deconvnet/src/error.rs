//! The error type of the DeconvNet crate. Every variant names what it is about (the file, the
//! sequence and frame, the capture or the configuration key).

use std::path::PathBuf;
use you2me_baselines::MethodError;
use you2me_core::{Capture, CoreError};

#[derive(Debug, thiserror::Error)]
pub enum DeconvError {
    #[error("invalid config for deconvnet: {0}")]
    Config(String),
    #[error("cannot train deconvnet: no training sequences were given")]
    NoTrainingData,
    #[error("cannot train deconvnet on {capture}: {message}")]
    Training { capture: Capture, message: String },
    #[error("sequence {sequence}: {message}")]
    Sequence { sequence: String, message: String },
    #[error("sequence {sequence}, frame {frame}: {message}")]
    Frame {
        sequence: String,
        frame: usize,
        message: String,
    },
    #[error("model in {dir} has no {capture} part (it was trained without {capture} sequences)")]
    MissingCapture { dir: PathBuf, capture: Capture },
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
    /// A model file exists but is not what this version of the crate wrote.
    #[error("{path}: {message}")]
    Artifact { path: PathBuf, message: String },
    /// A tensor operation failed; `context` says which step.
    #[error("{context}: {source}")]
    Tensor {
        context: String,
        #[source]
        source: candle_core::Error,
    },
    #[error(transparent)]
    Method(#[from] MethodError),
    #[error(transparent)]
    Core(#[from] CoreError),
}

impl DeconvError {
    pub(crate) fn config(message: impl Into<String>) -> Self {
        DeconvError::Config(message.into())
    }
    pub(crate) fn frame(sequence: &str, frame: usize, message: impl Into<String>) -> Self {
        DeconvError::Frame {
            sequence: sequence.to_string(),
            frame,
            message: message.into(),
        }
    }
    pub(crate) fn sequence(sequence: &str, message: impl Into<String>) -> Self {
        DeconvError::Sequence {
            sequence: sequence.to_string(),
            message: message.into(),
        }
    }
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        DeconvError::Io {
            path: path.into(),
            source,
        }
    }
    pub(crate) fn artifact(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        DeconvError::Artifact {
            path: path.into(),
            message: message.into(),
        }
    }

    /// As the [`you2me_baselines::FrameStepper`] trait speaks it: the structured variants
    /// where both types have them, the full message otherwise.
    pub(crate) fn into_method_error(self, sequence: &str) -> MethodError {
        match self {
            DeconvError::Method(m) => m,
            DeconvError::Core(c) => MethodError::Core(c),
            DeconvError::Io { path, source } => MethodError::Io { path, source },
            DeconvError::Json { path, source } => MethodError::Json { path, source },
            DeconvError::Artifact { path, message } => MethodError::Artifact { path, message },
            DeconvError::MissingCapture { dir, capture } => {
                MethodError::MissingCapture { dir, capture }
            }
            DeconvError::Sequence { sequence, message } => {
                MethodError::Sequence { sequence, message }
            }
            DeconvError::Frame {
                sequence,
                frame,
                message,
            } => MethodError::Frame {
                sequence,
                frame,
                message,
            },
            other => MethodError::Sequence {
                sequence: sequence.to_string(),
                message: other.to_string(),
            },
        }
    }
}

impl From<you2me_nn::NnError> for DeconvError {
    fn from(e: you2me_nn::NnError) -> Self {
        use you2me_nn::NnError;
        match e {
            NnError::Io { path, source } => DeconvError::Io { path, source },
            NnError::Artifact { path, message } => DeconvError::Artifact { path, message },
            NnError::Tensor { context, source } => DeconvError::Tensor { context, source },
            NnError::Core(c) => DeconvError::Core(c),
        }
    }
}

/// Attach a context to a candle error (`.ctx("forward")?`).
pub(crate) trait TensorCtx<T> {
    fn ctx(self, context: &str) -> Result<T, DeconvError>;
}

impl<T> TensorCtx<T> for candle_core::Result<T> {
    fn ctx(self, context: &str) -> Result<T, DeconvError> {
        self.map_err(|source| DeconvError::Tensor {
            context: context.to_string(),
            source,
        })
    }
}
