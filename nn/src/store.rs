//! Safetensors files of named tensors plus string metadata, written atomically
//! (`you2me_core::atomic`: a killed run never leaves a half-written file that loads) and with
//! bytes that depend only on their content.

use crate::error::NnError;
use candle_core::{Device, Tensor};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// The one safetensors metadata key that holds our metadata, as a JSON object with sorted
/// keys. Why one key: safetensors writes its metadata map in the map's iteration order, which
/// for a `HashMap` differs from run to run, so a file with several keys came out with
/// different bytes for the same seed.
const META_KEY: &str = "you2me";

/// Named tensors and the string metadata of a safetensors file.
pub type TensorFile = (HashMap<String, Tensor>, HashMap<String, String>);

/// Write named tensors plus string metadata as one safetensors file, atomically: the
/// metadata (e.g. a checkpoint's epoch) can never disagree with the tensors beside it.
pub fn write_tensors(
    path: &Path,
    tensors: &[(String, Tensor)],
    meta: HashMap<String, String>,
) -> Result<(), NnError> {
    let sorted: BTreeMap<String, String> = meta.into_iter().collect();
    let packed = serde_json::to_string(&sorted)
        .map_err(|e| NnError::artifact(path, format!("cannot serialise metadata: {e}")))?;
    let meta = HashMap::from([(META_KEY.to_string(), packed)]);
    let bytes = safetensors::serialize(tensors.iter().map(|(n, t)| (n.as_str(), t)), Some(meta))
        .map_err(|e| NnError::artifact(path, format!("cannot serialise tensors: {e}")))?;
    Ok(you2me_core::atomic::write_bytes(path, &bytes)?)
}

/// Read a safetensors file: its tensors and its metadata (packed under one key, or, in files
/// written before the metadata was packed, held directly).
pub fn read_tensors(path: &Path) -> Result<TensorFile, NnError> {
    let bytes = std::fs::read(path).map_err(|source| NnError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let bad = |e: String| NnError::artifact(path, format!("not a valid safetensors file: {e}"));
    let (_, header) =
        safetensors::SafeTensors::read_metadata(&bytes).map_err(|e| bad(e.to_string()))?;
    let raw = header.metadata().clone().unwrap_or_default();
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

#[cfg(test)]
mod tests {
    use super::*;

    fn meta(pairs: &[(&str, &str)]) -> HashMap<String, String> {
        pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect()
    }

    #[test]
    fn same_content_gives_the_same_bytes_and_reads_back() {
        let dir = tempfile::tempdir().unwrap();
        let t = Tensor::from_slice(&[1.0f32, 2.0, 3.0], 3, &Device::Cpu).unwrap();
        let tensors = vec![("w".to_string(), t)];
        let pairs: Vec<(String, String)> =
            (0..12).map(|i| (format!("k{i}"), i.to_string())).collect();
        let mut first = None;
        // a HashMap's order differs between instances; the bytes must not
        for round in 0..6 {
            let m: HashMap<String, String> = pairs.iter().cloned().collect();
            let path = dir.path().join(format!("{round}.safetensors"));
            write_tensors(&path, &tensors, m).unwrap();
            let bytes = std::fs::read(&path).unwrap();
            match &first {
                None => first = Some(bytes),
                Some(b) => assert_eq!(b, &bytes, "round {round}"),
            }
            let (t, m) = read_tensors(&path).unwrap();
            assert_eq!(m.len(), 12);
            assert_eq!(m["k7"], "7");
            assert_eq!(t["w"].to_vec1::<f32>().unwrap(), vec![1.0, 2.0, 3.0]);
        }
    }

    #[test]
    fn files_with_unpacked_metadata_still_read() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("old.safetensors");
        let t = Tensor::from_slice(&[4.0f32], 1, &Device::Cpu).unwrap();
        let bytes = safetensors::serialize([("w", &t)], Some(meta(&[("format", "x-1")]))).unwrap();
        std::fs::write(&path, bytes).unwrap();
        let (_, m) = read_tensors(&path).unwrap();
        assert_eq!(m["format"], "x-1");
        std::fs::write(&path, b"not a tensor file").unwrap();
        let e = read_tensors(&path).unwrap_err().to_string();
        assert!(
            e.contains("old.safetensors") && e.contains("not a valid safetensors"),
            "{e}"
        );
    }
}
