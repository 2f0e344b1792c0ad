//! Typed ingest errors; each names the file (and frame or line) at fault.

use std::path::{Path, PathBuf};
use you2me_features::FeatureError;

#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}{}: {message}", line.map(|l| format!(":{l}")).unwrap_or_default())]
    Parse {
        path: PathBuf,
        line: Option<usize>,
        message: String,
    },
    #[error("{sequence}: {message}")]
    Sequence { sequence: String, message: String },
    #[error(transparent)]
    Core(#[from] you2me_core::CoreError),
    #[error("{0}")]
    Usage(String),
}

impl IngestError {
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        IngestError::Io {
            path: path.into(),
            source,
        }
    }
    pub fn parse(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        IngestError::Parse {
            path: path.into(),
            line: None,
            message: message.into(),
        }
    }
    pub fn parse_line(path: impl Into<PathBuf>, line: usize, message: impl Into<String>) -> Self {
        IngestError::Parse {
            path: path.into(),
            line: Some(line),
            message: message.into(),
        }
    }
    pub fn seq(sequence: &str, message: impl Into<String>) -> Self {
        IngestError::Sequence {
            sequence: sequence.to_string(),
            message: message.into(),
        }
    }
}

pub type Result<T, E = IngestError> = std::result::Result<T, E>;

/// A feature crate error as an ingest error, keeping its file and line or frame.
pub(crate) fn feature_err(path: &Path, e: FeatureError) -> IngestError {
    match e {
        FeatureError::Io { path, source } => IngestError::io(path, source),
        FeatureError::Parse {
            path,
            line,
            message,
        } => IngestError::parse_line(path, line, message),
        FeatureError::Frame {
            path,
            frame,
            message,
        } => IngestError::parse(path, format!("frame {frame}: {message}")),
        other => IngestError::parse(path, other.to_string()),
    }
}
