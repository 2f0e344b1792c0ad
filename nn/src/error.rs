//! The errors of the shared network pieces. The networks' own error types convert them
//! variant by variant (a file error stays a file error), so messages read the same.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum NnError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A file exists but is not what this version of the tool wrote.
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
    Core(#[from] you2me_core::CoreError),
}

impl NnError {
    pub(crate) fn artifact(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        NnError::Artifact {
            path: path.into(),
            message: message.into(),
        }
    }
}

/// Attach a context to a candle error (`.ctx("optimiser step")?`).
pub(crate) trait TensorCtx<T> {
    fn ctx(self, context: &str) -> Result<T, NnError>;
}

impl<T> TensorCtx<T> for candle_core::Result<T> {
    fn ctx(self, context: &str) -> Result<T, NnError> {
        self.map_err(|source| NnError::Tensor {
            context: context.to_string(),
            source,
        })
    }
}
