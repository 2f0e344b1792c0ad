//! `DATA/manifest.json`: what ingest produced (INTERFACE.md).

use crate::error::{CoreError, Result};
use crate::format::WearerChoice;
use crate::sequence::{Activity, Capture};
use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ManifestEntry {
    pub sequence: String,
    pub capture: Capture,
    pub activity: Activity,
    pub frames: u32,
    /// Path of the MCAP relative to the data directory.
    pub file: String,
    /// sha256 of the MCAP file.
    pub sha256: String,
    /// sha256 over the inputs; a rerun skips the sequence while it is unchanged.
    pub input_hash: String,
    pub wearer: Option<WearerChoice>,
    pub warnings: Vec<String>,
    /// The release folder's own name, when it is not a plain name and the sequence was
    /// ingested under a safe one (`sequence::output_sequence_name`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub release_name: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Failure {
    pub sequence: String,
    pub capture: Capture,
    pub error: String,
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Manifest {
    pub tool_version: String,
    pub release_root: String,
    pub sequences: Vec<ManifestEntry>,
    #[serde(default)]
    pub failed: Vec<Failure>,
}

impl Manifest {
    pub fn read(path: &Path) -> Result<Manifest> {
        let text = std::fs::read_to_string(path).map_err(|e| CoreError::io(path, e))?;
        serde_json::from_str(&text).map_err(|e| CoreError::Json {
            path: path.to_path_buf(),
            source: e,
        })
    }
    pub fn write(&self, path: &Path) -> Result<()> {
        crate::atomic::write_json(path, self)
    }
    pub fn find(&self, capture: Capture, sequence: &str) -> Option<&ManifestEntry> {
        self.sequences
            .iter()
            .find(|e| e.capture == capture && e.sequence == sequence)
    }
    /// sha256 of the manifest's sequence table, used as the data's provenance hash.
    pub fn data_hash(&self) -> String {
        let mut h = sha2::Sha256::default();
        use sha2::Digest;
        for e in &self.sequences {
            h.update(e.capture.name().as_bytes());
            h.update(e.sequence.as_bytes());
            h.update(e.sha256.as_bytes());
        }
        hex(&h.finalize())
    }
}

/// Lower-case hex of bytes.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}
