//! Typed ingest errors; each names the file (and frame or line) at fault.

use std::path::PathBuf;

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
