//! Model artifacts on disk.
//!
//! Small things (cards, mean poses, parameters) are JSON: `serde_json` with round-trip floats
//! gives every f64 back bit-identical. Large arrays (a motion graph holds every training pose
//! and feature) go to a compact binary file of named little-endian f64 arrays, which is exact
//! by construction and ten times smaller than JSON:
//!
//! ```text
//! "Y2MARR01" | u32 count | count x (u32 name length | name | u64 n | n x f64)
//!            | u64 FNV-1a of all the bytes before
//! ```
//!
//! Every write goes through a temporary file and a rename (`you2me_core::atomic`), so an
//! interrupted training run never leaves a half-written model that loads.

use crate::error::MethodError;
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

const MAGIC: &[u8; 8] = b"Y2MARR01";

fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), MethodError> {
    Ok(you2me_core::atomic::write_json(path, value)?)
}

pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T, MethodError> {
    let text = std::fs::read_to_string(path).map_err(|e| MethodError::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| MethodError::Json {
        path: path.to_path_buf(),
        source: e,
    })
}

/// Named f64 arrays, written and read as one file.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Arrays {
    map: BTreeMap<String, Vec<f64>>,
}

impl Arrays {
    pub fn put(&mut self, name: &str, values: Vec<f64>) {
        self.map.insert(name.to_string(), values);
    }
    /// Indices are stored as f64, which holds every integer below 2^53 exactly.
    pub fn put_u32(&mut self, name: &str, values: &[u32]) {
        self.put(name, values.iter().map(|&v| v as f64).collect());
    }

    pub fn write(&self, path: &Path) -> Result<(), MethodError> {
        let total: usize = self
            .map
            .iter()
            .map(|(k, v)| 12 + k.len() + 8 * v.len())
            .sum();
        let mut buf = Vec::with_capacity(total + 20);
        buf.extend_from_slice(MAGIC);
        buf.extend_from_slice(&(self.map.len() as u32).to_le_bytes());
        for (name, values) in &self.map {
            buf.extend_from_slice(&(name.len() as u32).to_le_bytes());
            buf.extend_from_slice(name.as_bytes());
            buf.extend_from_slice(&(values.len() as u64).to_le_bytes());
            for v in values {
                buf.extend_from_slice(&v.to_le_bytes());
            }
        }
        let h = fnv1a(&buf);
        buf.extend_from_slice(&h.to_le_bytes());
        Ok(you2me_core::atomic::write_bytes(path, &buf)?)
    }

    pub fn read(path: &Path) -> Result<Arrays, MethodError> {
        let buf = std::fs::read(path).map_err(|e| MethodError::io(path, e))?;
        let bad = |m: &str| MethodError::artifact(path, format!("not a valid array file: {m}"));
        if buf.len() < MAGIC.len() + 12 || &buf[..8] != MAGIC {
            return Err(bad("wrong magic or too short"));
        }
        let (body, tail) = buf.split_at(buf.len() - 8);
        let mut sum = [0u8; 8];
        sum.copy_from_slice(tail);
        if fnv1a(body) != u64::from_le_bytes(sum) {
            return Err(bad("checksum mismatch (truncated or modified)"));
        }
        let mut pos = 8usize;
        let mut take = |n: usize| -> Result<&[u8], MethodError> {
            let end = pos
                .checked_add(n)
                .filter(|&e| e <= body.len())
                .ok_or_else(|| bad("record runs past the end"))?;
            let s = &body[pos..end];
            pos = end;
            Ok(s)
        };
        let u32_of = |s: &[u8]| {
            let mut a = [0u8; 4];
            a.copy_from_slice(s);
            u32::from_le_bytes(a)
        };
        let count = u32_of(take(4)?);
        let mut map = BTreeMap::new();
        for _ in 0..count {
            let name_len = u32_of(take(4)?) as usize;
            let name = std::str::from_utf8(take(name_len)?)
                .map_err(|_| bad("array name is not UTF-8"))?
                .to_string();
            let mut a = [0u8; 8];
            a.copy_from_slice(take(8)?);
            let n = u64::from_le_bytes(a);
            let bytes = usize::try_from(n)
                .ok()
                .and_then(|n| n.checked_mul(8))
                .ok_or_else(|| bad("array too long"))?;
            let raw = take(bytes)?;
            let values = raw
                .chunks_exact(8)
                .map(|c| {
                    let mut a = [0u8; 8];
                    a.copy_from_slice(c);
                    f64::from_le_bytes(a)
                })
                .collect();
            map.insert(name, values);
        }
        if pos != body.len() {
            return Err(bad("trailing bytes"));
        }
        Ok(Arrays { map })
    }

    /// Remove and return an array, checking its length when `len` is given.
    pub fn take(
        &mut self,
        path: &Path,
        name: &str,
        len: Option<usize>,
    ) -> Result<Vec<f64>, MethodError> {
        let v = self
            .map
            .remove(name)
            .ok_or_else(|| MethodError::artifact(path, format!("array `{name}` is missing")))?;
        if let Some(len) = len {
            if v.len() != len {
                return Err(MethodError::artifact(
                    path,
                    format!("array `{name}` has {} values, expected {len}", v.len()),
                ));
            }
        }
        Ok(v)
    }

    /// An index array: every value must be an integer below `bound`.
    pub fn take_u32(
        &mut self,
        path: &Path,
        name: &str,
        len: Option<usize>,
        bound: u64,
    ) -> Result<Vec<u32>, MethodError> {
        let v = self.take(path, name, len)?;
        v.iter()
            .map(|&x| {
                if x >= 0.0 && x.fract() == 0.0 && (x as u64) < bound && x <= u32::MAX as f64 {
                    Ok(x as u32)
                } else {
                    Err(MethodError::artifact(
                        path,
                        format!("array `{name}` holds {x}, not an index below {bound}"),
                    ))
                }
            })
            .collect()
    }

    /// A float array whose values must all be finite.
    pub fn take_finite(
        &mut self,
        path: &Path,
        name: &str,
        len: Option<usize>,
    ) -> Result<Vec<f64>, MethodError> {
        let v = self.take(path, name, len)?;
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(MethodError::artifact(
                path,
                format!("array `{name}` has a non-finite value at {i}"),
            ));
        }
        Ok(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arrays_round_trip_bit_exact_and_detect_damage() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.bin");
        let mut a = Arrays::default();
        a.put(
            "x",
            vec![0.1, -0.0, f64::MIN_POSITIVE, 1e300, std::f64::consts::PI],
        );
        a.put_u32("i", &[0, 7, u32::MAX]);
        a.put("empty", vec![]);
        a.write(&p).unwrap();
        let b = Arrays::read(&p).unwrap();
        assert_eq!(a.map.len(), b.map.len());
        for (k, v) in &a.map {
            let w = &b.map[k];
            assert!(
                v.iter().zip(w).all(|(x, y)| x.to_bits() == y.to_bits()),
                "{k}"
            );
        }
        let mut b = b;
        assert_eq!(
            b.take_u32(&p, "i", Some(3), u32::MAX as u64 + 1).unwrap(),
            vec![0, 7, u32::MAX]
        );
        assert!(b.take(&p, "x", Some(4)).is_err());
        assert!(b.take(&p, "missing", None).is_err());

        let mut bytes = std::fs::read(&p).unwrap();
        bytes[20] ^= 1;
        std::fs::write(&p, &bytes).unwrap();
        assert!(Arrays::read(&p)
            .unwrap_err()
            .to_string()
            .contains("checksum"));
        std::fs::write(&p, &bytes[..10]).unwrap();
        assert!(Arrays::read(&p).is_err());
    }
}
