//! Files of a model folder. Tensors go to safetensors, everything else to JSON (round-trip
//! floats). Every write goes to a temporary name in the same folder, is synced and renamed
//! (`you2me_core::atomic`), so a killed run never leaves a half-written file that loads.

use crate::error::ModelError;
use candle_core::{Device, Tensor};
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::collections::HashMap;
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

/// The one safetensors metadata key that holds our metadata, as a JSON object with sorted
/// keys. Why one key: safetensors writes its metadata map in the map's iteration order, which
/// for a `HashMap` differs from run to run, so a checkpoint with several keys came out with
/// different bytes for the same seed.
const META_KEY: &str = "you2me";

/// Write named tensors plus string metadata as one safetensors file, atomically: the
/// metadata (e.g. a checkpoint's epoch) can never disagree with the tensors beside it.
pub fn write_tensors(
    path: &Path,
    tensors: &[(String, Tensor)],
    meta: HashMap<String, String>,
) -> Result<(), ModelError> {
    let sorted: std::collections::BTreeMap<String, String> = meta.into_iter().collect();
    let packed = serde_json::to_string(&sorted)
        .map_err(|e| ModelError::artifact(path, format!("cannot serialise metadata: {e}")))?;
    let meta = HashMap::from([(META_KEY.to_string(), packed)]);
    let bytes = safetensors::serialize(tensors.iter().map(|(n, t)| (n.as_str(), t)), Some(meta))
        .map_err(|e| ModelError::artifact(path, format!("cannot serialise tensors: {e}")))?;
    Ok(you2me_core::atomic::write_bytes(path, &bytes)?)
}

/// Named tensors and the string metadata of a safetensors file.
pub type TensorFile = (HashMap<String, Tensor>, HashMap<String, String>);

/// Read a safetensors file: its tensors and its metadata.
pub fn read_tensors(path: &Path) -> Result<TensorFile, ModelError> {
    let bytes = std::fs::read(path).map_err(|e| ModelError::io(path, e))?;
    let bad = |e: String| ModelError::artifact(path, format!("not a valid safetensors file: {e}"));
    let (_, header) =
        safetensors::SafeTensors::read_metadata(&bytes).map_err(|e| bad(e.to_string()))?;
    let raw = header.metadata().clone().unwrap_or_default();
    // files written before the metadata was packed into one key hold it directly
    let meta = match raw.get(META_KEY) {
        Some(packed) => {
            serde_json::from_str(packed).map_err(|e| bad(format!("metadata `{META_KEY}`: {e}")))?
        }
        None => raw,
    };
    let tensors = candle_core::safetensors::load_buffer(&bytes, &Device::Cpu)
        .map_err(|e| bad(e.to_string()))?;
    Ok((tensors, meta))
}

pub use you2me_core::fingerprint::Fnv;
