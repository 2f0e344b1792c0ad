//! The error of a run: a message naming what is wrong (a folder, a sequence, a frame), or the
//! error of the crate that failed, unchanged.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The request cannot be served as given (no manifest, an unknown split, a missing model).
    #[error("{0}")]
    Invalid(String),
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
    #[error("cannot create a temporary file for the per-frame errors")]
    Spill(#[source] std::io::Error),
    #[error(transparent)]
    Core(#[from] you2me_core::CoreError),
    #[error(transparent)]
    Eval(#[from] you2me_eval::EvalError),
    #[error(transparent)]
    Method(#[from] you2me_baselines::MethodError),
    #[error(transparent)]
    Model(#[from] you2me_model::ModelError),
    #[error(transparent)]
    Deconv(#[from] you2me_deconvnet::DeconvError),
    #[error(transparent)]
    Report(#[from] you2me_reports::ReportError),
    #[error(transparent)]
    Viewer(#[from] you2me_viewer::ViewerError),
}

/// Return early with a [`RunError::Invalid`] message.
macro_rules! fail {
    ($($arg:tt)*) => {
        return Err($crate::error::RunError::Invalid(format!($($arg)*)))
    };
}
pub(crate) use fail;
