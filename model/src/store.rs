//! Files of a model folder. Tensors go to safetensors (`you2me_nn::store`), everything else
//! to JSON (round-trip floats). Every write goes to a temporary name in the same folder, is
//! synced and renamed (`you2me_core::atomic`), so a killed run never leaves a half-written
//! file that loads.

use crate::error::ModelError;
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::path::Path;

pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), ModelError> {
    Ok(you2me_core::atomic::write_json(path, value)?)
}

pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T, ModelError> {
    let text = std::fs::read_to_string(path).map_err(|e| ModelError::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| ModelError::Json {
        path: path.to_path_buf(),
        source: e,
    })
}

pub use you2me_core::fingerprint::Fnv;
pub use you2me_nn::store::{read_tensors, write_tensors};
