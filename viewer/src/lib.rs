//! A method's predictions beside the truth, for Foxglove and the viewers that read its formats.
//!
//! * [`PredictionsMcap`] writes one sequence's predictions file: both skeletons in the
//!   wearer's person-centric frame as `foxglove.SceneUpdate`, the chest-camera frames as
//!   `foxglove.CompressedImage`, and the per-frame error of each protocol as a plottable JSON
//!   topic. The Foxglove messages are the official `foxglove` crate's types and schemas
//!   (protobuf); the file is written with the `mcap` crate, so its bytes depend only on its
//!   inputs (the crate's own writer numbers channels from a process-wide counter).
//! * [`play`] serves MCAP files live over the Foxglove WebSocket protocol (the crate's
//!   server), messages merged by log time and sent at the capture's rate.
//!
//! It reads poses and frames from `you2me-core` and never scores: the errors it draws are
//! handed to it by the eval runner.

mod play;
mod record;

pub use play::{play, Player, PlayerOptions};
pub use record::{PredictionsMcap, ERROR_SCHEMA, SKELETON_TOPIC};

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum ViewerError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Mcap { path: PathBuf, message: String },
    #[error("WebSocket server: {0}")]
    Server(String),
    #[error(transparent)]
    Core(#[from] you2me_core::CoreError),
}

impl ViewerError {
    fn mcap(path: &std::path::Path, e: impl std::fmt::Display) -> Self {
        ViewerError::Mcap {
            path: path.to_path_buf(),
            message: e.to_string(),
        }
    }
}

#[cfg(test)]
mod tests;
