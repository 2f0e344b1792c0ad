//! Tolerant, bounded readers for the release's small text and JSON files.
//!
//! Real files have CRLF line ends, exponents (`1.2e-05`), `NaN` tokens and sometimes no final
//! newline; all of that is accepted. What is not accepted, with an error naming the file and
//! line: a non-numeric token, a wrong number count, or a file above the size limit.

use crate::error::{IngestError, Result};
use std::io::Read;
use std::path::Path;

/// Largest text file read (a pose or homography file is about 1 kB).
pub const MAX_TEXT_BYTES: u64 = 1 << 20;
/// Largest JSON file read (an OpenPose or Panoptic frame is a few kB).
pub const MAX_JSON_BYTES: u64 = 16 << 20;

/// Read a whole file, refusing anything larger than `limit` bytes.
pub fn read_limited(path: &Path, limit: u64) -> Result<Vec<u8>> {
    let f = std::fs::File::open(path).map_err(|e| IngestError::io(path, e))?;
    let mut buf = Vec::new();
    f.take(limit + 1)
        .read_to_end(&mut buf)
        .map_err(|e| IngestError::io(path, e))?;
    if buf.len() as u64 > limit {
        return Err(IngestError::parse(
            path,
            format!("file is larger than the {limit}-byte limit"),
        ));
    }
    Ok(buf)
}

/// Parse one number token: decimals, exponents, `NaN`/`nan`. Infinite values are rejected.
pub fn parse_number(token: &str) -> Option<f64> {
    let t = token.trim();
    if t.eq_ignore_ascii_case("nan") || t.eq_ignore_ascii_case("-nan") {
        return Some(f64::NAN);
    }
    // Rust's parser accepts "inf" and "infinity"; the release never has them.
    if t.chars()
        .any(|c| c.is_ascii_alphabetic() && c != 'e' && c != 'E')
    {
        return None;
    }
    let v: f64 = t.parse().ok()?;
    v.is_finite().then_some(v)
}

/// All numbers of a text file, separated by whitespace and/or commas, across lines.
/// Returns the numbers with the 1-based line each came from.
pub fn numbers(path: &Path) -> Result<Vec<f64>> {
    let bytes = read_limited(path, MAX_TEXT_BYTES)?;
    let text =
        std::str::from_utf8(&bytes).map_err(|_| IngestError::parse(path, "not UTF-8 text"))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        for tok in line
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|t| !t.is_empty())
        {
            let v = parse_number(tok).ok_or_else(|| {
                IngestError::parse_line(path, i + 1, format!("not a number: {tok:?}"))
            })?;
            out.push(v);
        }
    }
    Ok(out)
}

/// Exactly `n` numbers from a text file.
pub fn numbers_exact(path: &Path, n: usize) -> Result<Vec<f64>> {
    let v = numbers(path)?;
    if v.len() != n {
        return Err(IngestError::parse(
            path,
            format!("expected {n} numbers, found {}", v.len()),
        ));
    }
    Ok(v)
}

/// Parse a JSON file (bounded size; serde_json bounds nesting depth at 128).
pub fn json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let bytes = read_limited(path, MAX_JSON_BYTES)?;
    serde_json::from_slice(&bytes)
        .map_err(|e| IngestError::parse_line(path, e.line(), format!("invalid JSON: {e}")))
}

/// `imxx12.jpg` with prefix `imxx` and suffix `.jpg` -> 12. Rejects zero padding and 0.
pub fn frame_number(name: &str, prefix: &str, suffix: &str) -> Option<u32> {
    let digits = name.strip_prefix(prefix)?.strip_suffix(suffix)?;
    if digits.is_empty() || digits.len() > 9 || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    if digits.len() > 1 && digits.starts_with('0') {
        return None;
    }
    digits.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn real_file_quirks_are_accepted() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("p1.txt");
        std::fs::write(&p, "0.5 0.5,0.5\r\n1.2e-05 -3E+2 NaN").unwrap();
        let v = numbers(&p).unwrap();
        assert_eq!(v.len(), 6);
        assert_eq!(v[3], 1.2e-05);
        assert_eq!(v[4], -300.0);
        assert!(v[5].is_nan());
        assert!(numbers_exact(&p, 7).is_err());
    }

    #[test]
    fn bad_tokens_name_the_line() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("p2.txt");
        std::fs::write(&p, "1 2\n3 x4\n").unwrap();
        let e = numbers(&p).unwrap_err().to_string();
        assert!(e.contains("p2.txt:2") && e.contains("x4"), "{e}");
        std::fs::write(&p, "inf 1").unwrap();
        assert!(numbers(&p).is_err());
    }

    #[test]
    fn huge_files_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("big.txt");
        std::fs::write(&p, vec![b'1'; (MAX_TEXT_BYTES + 10) as usize]).unwrap();
        assert!(numbers(&p).unwrap_err().to_string().contains("limit"));
    }

    #[test]
    fn frame_numbers() {
        assert_eq!(frame_number("imxx12.jpg", "imxx", ".jpg"), Some(12));
        assert_eq!(frame_number("imxx012.jpg", "imxx", ".jpg"), None);
        assert_eq!(frame_number("imxx.jpg", "imxx", ".jpg"), None);
        assert_eq!(
            frame_number("imxx3_keypoints.json", "imxx", "_keypoints.json"),
            Some(3)
        );
    }
}
