//! A model folder as the runner sees it: where its card and timing live, whether it is
//! complete, and its card as JSON for provenance. The method crates write the weights and the
//! card (card last, so a folder with a card is complete); the runner adds the timing.

use crate::error::RunError;
use std::path::{Path, PathBuf};
use you2me_baselines::MODEL_CARD_FILE;

/// The file of a model folder that holds its wall-clock training time, kept apart from the
/// byte-identical model card.
pub const TIMING_FILE: &str = "timing.json";

/// One method's model folder (`DATA/models/<method>` unless given).
#[derive(Debug, Clone)]
pub struct ModelFolder {
    dir: PathBuf,
}

impl ModelFolder {
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        ModelFolder { dir: dir.into() }
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// `model.json`, written last by every method crate.
    pub fn card_path(&self) -> PathBuf {
        self.dir.join(MODEL_CARD_FILE)
    }

    /// Whether training finished: the card exists.
    pub fn is_complete(&self) -> bool {
        self.card_path().exists()
    }

    /// Record the wall-clock training time beside the card.
    pub fn write_timing(&self, training_seconds: f64) -> Result<(), RunError> {
        you2me_core::atomic::write_json(
            &self.dir.join(TIMING_FILE),
            &serde_json::json!({ "training_seconds": training_seconds }),
        )?;
        Ok(())
    }

    /// The card as JSON, for the provenance of results.
    pub fn card_json(&self) -> Result<serde_json::Value, RunError> {
        let path = self.card_path();
        let text = std::fs::read_to_string(&path).map_err(|source| RunError::Io {
            path: path.clone(),
            source,
        })?;
        serde_json::from_str(&text).map_err(|source| RunError::Json { path, source })
    }
}
