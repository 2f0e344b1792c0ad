//! The error type of the model crate. Every variant names what it is about (the file, the
//! sequence, the capture or the configuration key), so a user can act on the message alone.

use std::path::PathBuf;
use you2me_baselines::MethodError;
use you2me_core::{Capture, CoreError};

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("unknown method {0:?}; the You2Me methods are {methods}", methods = crate::METHODS.join(", "))]
    UnknownMethod(String),
    #[error("invalid config for {method}: {message}")]
    Config { method: String, message: String },
    #[error("cannot train {method}: no training sequences were given")]
    NoTrainingData { method: String },
    #[error("cannot train {method} on {capture}: {message}")]
    Training {
        method: String,
        capture: Capture,
        message: String,
    },
    #[error("sequence {sequence}: {message}")]
    Sequence { sequence: String, message: String },
    /// The requested o_t source cannot be used with this model or sequence.
    #[error("o_t source {source_name}: {message}")]
    OtSource {
        source_name: String,
        message: String,
    },
    #[error("model in {dir} has no {capture} part (it was trained without {capture} sequences); train it on data that includes {capture} sequences")]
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
    /// A model file exists but is not what this version of the tool wrote.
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

impl ModelError {
    pub(crate) fn config(method: &str, message: impl Into<String>) -> Self {
        ModelError::Config {
            method: method.to_string(),
            message: message.into(),
        }
    }
    pub(crate) fn training(method: &str, capture: Capture, message: impl Into<String>) -> Self {
        ModelError::Training {
            method: method.to_string(),
            capture,
            message: message.into(),
        }
    }
    pub(crate) fn sequence(sequence: &str, message: impl Into<String>) -> Self {
        ModelError::Sequence {
            sequence: sequence.to_string(),
            message: message.into(),
        }
    }
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        ModelError::Io {
            path: path.into(),
            source,
        }
    }
    pub(crate) fn artifact(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        ModelError::Artifact {
            path: path.into(),
            message: message.into(),
        }
    }
    pub(crate) fn ot(source_name: &str, message: impl Into<String>) -> Self {
        ModelError::OtSource {
            source_name: source_name.to_string(),
            message: message.into(),
        }
    }
}

impl From<you2me_nn::NnError> for ModelError {
    fn from(e: you2me_nn::NnError) -> Self {
        use you2me_nn::NnError;
        match e {
            NnError::Io { path, source } => ModelError::Io { path, source },
            NnError::Artifact { path, message } => ModelError::Artifact { path, message },
            NnError::Tensor { context, source } => ModelError::Tensor { context, source },
            NnError::Core(c) => ModelError::Core(c),
        }
    }
}

/// Attach a context to a candle error (`.ctx("forward of upper")?`).
pub(crate) trait TensorCtx<T> {
    fn ctx(self, context: &str) -> Result<T, ModelError>;
}

impl<T> TensorCtx<T> for candle_core::Result<T> {
    fn ctx(self, context: &str) -> Result<T, ModelError> {
        self.map_err(|source| ModelError::Tensor {
            context: context.to_string(),
            source,
        })
    }
}

/// The [`you2me_baselines::Method`] trait speaks [`MethodError`]; keep the structured variants
/// where both types have them and carry the full message otherwise.
pub(crate) fn to_method_error(e: ModelError, sequence: &str) -> MethodError {
    match e {
        ModelError::Method(m) => m,
        ModelError::Core(c) => MethodError::Core(c),
        ModelError::Io { path, source } => MethodError::Io { path, source },
        ModelError::Json { path, source } => MethodError::Json { path, source },
        ModelError::Artifact { path, message } => MethodError::Artifact { path, message },
        ModelError::MissingCapture { dir, capture } => MethodError::MissingCapture { dir, capture },
        ModelError::Sequence { sequence, message } => MethodError::Sequence { sequence, message },
        other => MethodError::Sequence {
            sequence: sequence.to_string(),
            message: other.to_string(),
        },
    }
}
