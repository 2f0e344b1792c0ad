//! Safetensors files (tensors + string metadata), written atomically with bytes that depend
//! only on their content (`you2me_nn::store`); tensors come back in name order.

use crate::error::DeconvError;
use candle_core::Tensor;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

pub use you2me_core::fingerprint::{mix, Fnv};

pub fn write_tensors(
    path: &Path,
    tensors: &[(String, Tensor)],
    meta: HashMap<String, String>,
) -> Result<(), DeconvError> {
    Ok(you2me_nn::store::write_tensors(path, tensors, meta)?)
}

/// Named tensors and the string metadata of a safetensors file.
pub type TensorFile = (BTreeMap<String, Tensor>, HashMap<String, String>);

pub fn read_tensors(path: &Path) -> Result<TensorFile, DeconvError> {
    let (tensors, meta) = you2me_nn::store::read_tensors(path)?;
    Ok((tensors.into_iter().collect(), meta))
}
