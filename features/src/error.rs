use std::path::PathBuf;

/// Everything that can go wrong in this crate.
#[derive(Debug, thiserror::Error)]
pub enum FeatureError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{context}: OpenCV: {message}")]
    OpenCv { context: String, message: String },
    #[error("{path}:{line}: {message}")]
    Parse {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("invalid input: {0}")]
    Input(String),
    /// A bad value in one frame of a per-frame file (e.g. an imported `.npy` row).
    #[error("{path}: frame {frame}: {message}")]
    Frame {
        path: PathBuf,
        frame: usize,
        message: String,
    },
    #[error("degenerate homography fit: {0}")]
    Degenerate(String),
    /// `best`: the correlation of the best alignment found, when there was one (a caller that
    /// compares candidate streams must not prefer a weaker one because this one was refused).
    #[error("synchronisation refused: {message}")]
    SyncRefused { message: String, best: Option<f64> },
}

impl FeatureError {
    pub(crate) fn cv(context: impl Into<String>) -> impl FnOnce(opencv::Error) -> FeatureError {
        let context = context.into();
        move |e| FeatureError::OpenCv {
            context,
            message: e.to_string(),
        }
    }

    pub(crate) fn parse(
        path: &std::path::Path,
        line: usize,
        message: impl Into<String>,
    ) -> FeatureError {
        FeatureError::Parse {
            path: path.to_path_buf(),
            line,
            message: message.into(),
        }
    }
}
