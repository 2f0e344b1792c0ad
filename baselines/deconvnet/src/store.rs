//! Safetensors files (tensors + string metadata), written atomically.

use crate::error::DeconvError;
use candle_core::{Device, Tensor};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

pub fn write_tensors(
    path: &Path,
    tensors: &[(String, Tensor)],
    meta: HashMap<String, String>,
) -> Result<(), DeconvError> {
    let bytes = safetensors::serialize(tensors.iter().map(|(n, t)| (n.as_str(), t)), Some(meta))
        .map_err(|e| DeconvError::artifact(path, format!("cannot serialise tensors: {e}")))?;
    Ok(you2me_core::atomic::write_bytes(path, &bytes)?)
}

/// Named tensors and the string metadata of a safetensors file.
pub type TensorFile = (BTreeMap<String, Tensor>, HashMap<String, String>);

pub fn read_tensors(path: &Path) -> Result<TensorFile, DeconvError> {
    let bytes = std::fs::read(path).map_err(|e| DeconvError::io(path, e))?;
    let bad = |e: String| DeconvError::artifact(path, format!("not a valid safetensors file: {e}"));
    let (_, header) =
        safetensors::SafeTensors::read_metadata(&bytes).map_err(|e| bad(e.to_string()))?;
    let meta = header.metadata().clone().unwrap_or_default();
    let tensors = candle_core::safetensors::load_buffer(&bytes, &Device::Cpu)
        .map_err(|e| bad(e.to_string()))?;
    Ok((tensors.into_iter().collect(), meta))
}

pub use you2me_core::fingerprint::Fnv;

/// A seed for one named random stream.
pub fn mix(seed: u64, tag: &str, extra: u64) -> u64 {
    let mut h = Fnv::default();
    h.u64(seed);
    h.str(tag);
    h.u64(extra);
    h.finish()
}
