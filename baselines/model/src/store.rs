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
    serde_json::from_str(&text).map_err(|e| ModelError::Json { path: path.to_path_buf(), source: e })
}

/// Write named tensors plus string metadata as one safetensors file, atomically: the
/// metadata (e.g. a checkpoint's epoch) can never disagree with the tensors beside it.
pub fn write_tensors(path: &Path, tensors: &[(String, Tensor)], meta: HashMap<String, String>) -> Result<(), ModelError> {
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
    let (_, header) = safetensors::SafeTensors::read_metadata(&bytes).map_err(|e| bad(e.to_string()))?;
    let meta = header.metadata().clone().unwrap_or_default();
    let tensors = candle_core::safetensors::load_buffer(&bytes, &Device::Cpu).map_err(|e| bad(e.to_string()))?;
    Ok((tensors, meta))
}

/// FNV-1a, for fingerprints of training inputs (not for security).
#[derive(Debug, Clone, Copy)]
pub struct Fnv(u64);

impl Default for Fnv {
    fn default() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv {
    pub fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= x as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    pub fn str(&mut self, s: &str) {
        self.u64(s.len() as u64);
        self.bytes(s.as_bytes());
    }
    pub fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }
    pub fn f32s(&mut self, v: &[f32]) {
        self.u64(v.len() as u64);
        for x in v {
            self.bytes(&x.to_bits().to_le_bytes());
        }
    }
    pub fn finish(&self) -> u64 {
        self.0
    }
}
