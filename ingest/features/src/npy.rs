//! Scene features imported from a numpy `.npy` file (the paper's s_t, computed elsewhere).
//!
//! Format (NEP 1, versions 1.0, 2.0, 3.0): magic `\x93NUMPY`, major, minor, a little-endian
//! header length (u16 for 1.x, u32 otherwise), then a Python dict literal with `descr`,
//! `fortran_order` and `shape`, then the raw data.

use crate::FeatureError;
use std::path::Path;

fn bad(path: &Path, msg: impl Into<String>) -> FeatureError {
    FeatureError::parse(path, 1, msg)
}

/// The value text of `'key':` in the header dict.
fn field<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let pat_s = format!("'{key}'");
    let pat_d = format!("\"{key}\"");
    let i = header.find(&pat_s).map(|i| i + pat_s.len()).or_else(|| header.find(&pat_d).map(|i| i + pat_d.len()))?;
    let rest = header[i..].trim_start().strip_prefix(':')?.trim_start();
    Some(rest)
}

/// Read a `frames x D` (or 1-D: `D`, one frame) float32 or float64 `.npy`, little or big
/// endian, C or Fortran order.
pub fn scene_from_npy(path: &Path) -> Result<Vec<Vec<f32>>, FeatureError> {
    let bytes = std::fs::read(path).map_err(|source| FeatureError::Io { path: path.to_path_buf(), source })?;
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(bad(path, "not a .npy file (no \\x93NUMPY magic)"));
    }
    let major = bytes[6];
    let (hlen, start): (usize, usize) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 => {
            if bytes.len() < 12 {
                return Err(bad(path, "truncated header"));
            }
            (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12)
        }
        v => return Err(bad(path, format!("unsupported .npy version {v}"))),
    };
    let end = start.checked_add(hlen).filter(|&e| e <= bytes.len()).ok_or_else(|| bad(path, "header longer than the file"))?;
    let header = std::str::from_utf8(&bytes[start..end]).map_err(|_| bad(path, "header is not text"))?;
    let descr = field(header, "descr").ok_or_else(|| bad(path, "header has no 'descr'"))?;
    let descr = descr.trim_start_matches(['\'', '"']);
    let descr: String = descr.chars().take_while(|c| *c != '\'' && *c != '"').collect();
    let (big, size) = match descr.as_str() {
        "<f4" | "=f4" | "|f4" => (false, 4),
        ">f4" => (true, 4),
        "<f8" | "=f8" | "|f8" => (false, 8),
        ">f8" => (true, 8),
        d => return Err(bad(path, format!("dtype {d} is not float32 or float64"))),
    };
    let fortran = match field(header, "fortran_order") {
        Some(v) if v.starts_with("True") => true,
        Some(v) if v.starts_with("False") => false,
        _ => return Err(bad(path, "header has no boolean 'fortran_order'")),
    };
    let shape_txt = field(header, "shape").and_then(|v| v.strip_prefix('(')).and_then(|v| v.split(')').next()).ok_or_else(|| bad(path, "header has no 'shape' tuple"))?;
    let dims: Vec<usize> = shape_txt
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.trim_end_matches('L').parse::<usize>().map_err(|_| bad(path, format!("shape entry `{s}` is not a size"))))
        .collect::<Result<_, _>>()?;
    let (rows, cols) = match dims.as_slice() {
        [d] => (1, *d),
        [r, c] => (*r, *c),
        _ => return Err(bad(path, format!("shape {dims:?}: expected frames x D"))),
    };
    if rows == 0 || cols == 0 {
        return Err(bad(path, format!("shape {rows}x{cols} holds no feature")));
    }
    // checked: a shape from a corrupt header must not overflow or size an allocation
    // (found by fuzzing npy_scene)
    let need = rows.checked_mul(cols).and_then(|n| n.checked_mul(size)).ok_or_else(|| bad(path, "shape overflows"))?;
    let data = &bytes[end..];
    if data.len() != need {
        return Err(bad(path, format!("shape {rows}x{cols} of {size}-byte floats needs {need} data bytes, file has {}", data.len())));
    }
    let value = |i: usize| -> f32 {
        let b = &data[i * size..(i + 1) * size];
        if size == 4 {
            let a = [b[0], b[1], b[2], b[3]];
            if big { f32::from_be_bytes(a) } else { f32::from_le_bytes(a) }
        } else {
            let a = [b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]];
            (if big { f64::from_be_bytes(a) } else { f64::from_le_bytes(a) }) as f32
        }
    };
    let mut out = Vec::with_capacity(rows);
    for r in 0..rows {
        let row: Vec<f32> = (0..cols).map(|c| value(if fortran { c * rows + r } else { r * cols + c })).collect();
        if let Some(c) = row.iter().position(|x| !x.is_finite()) {
            return Err(FeatureError::Input(format!("{}: frame {} value {} is not finite", path.display(), r + 1, c + 1)));
        }
        out.push(row);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_npy(path: &Path, descr: &str, fortran: bool, shape: &str, data: &[u8]) {
        let mut h = format!("{{'descr': '{descr}', 'fortran_order': {}, 'shape': {shape}, }}", if fortran { "True" } else { "False" });
        while (10 + h.len() + 1) % 64 != 0 {
            h.push(' ');
        }
        h.push('\n');
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        b.extend_from_slice(&(h.len() as u16).to_le_bytes());
        b.extend_from_slice(h.as_bytes());
        b.extend_from_slice(data);
        std::fs::write(path, b).unwrap();
    }

    #[test]
    fn hand_written_files_in_every_layout() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.npy");
        let v: Vec<f32> = (0..6).map(|i| i as f32 * 0.5).collect();
        write_npy(&p, "<f4", false, "(2, 3)", &v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<_>>());
        assert_eq!(scene_from_npy(&p).unwrap(), vec![vec![0.0, 0.5, 1.0], vec![1.5, 2.0, 2.5]]);
        // Fortran order, big-endian float64: column-major data
        let col: Vec<f64> = vec![0.0, 1.5, 0.5, 2.0, 1.0, 2.5];
        write_npy(&p, ">f8", true, "(2, 3)", &col.iter().flat_map(|x| x.to_be_bytes()).collect::<Vec<_>>());
        assert_eq!(scene_from_npy(&p).unwrap(), vec![vec![0.0, 0.5, 1.0], vec![1.5, 2.0, 2.5]]);
        write_npy(&p, "<i8", false, "(2, 3)", &[0u8; 48]);
        assert!(scene_from_npy(&p).unwrap_err().to_string().contains("a.npy"));
        write_npy(&p, "<f4", false, "(2, 3)", &[0u8; 20]);
        assert!(scene_from_npy(&p).is_err());
        std::fs::write(&p, b"garbage").unwrap();
        assert!(scene_from_npy(&p).is_err());
        // fuzzer finds: a shape whose byte count overflows, and a huge row count of width 0
        write_npy(&p, "<f8", false, "(4, 6666666666666666666)", &[0u8; 8]);
        assert!(scene_from_npy(&p).unwrap_err().to_string().contains("overflows"));
        write_npy(&p, "<f4", false, "(6666666666666666666, 0)", &[]);
        assert!(scene_from_npy(&p).unwrap_err().to_string().contains("no feature"));
    }

    #[test]
    fn numpy_written_files_if_python_has_numpy() {
        let dir = tempfile::tempdir().unwrap();
        let script = format!(
            "import numpy as np\nnp.save('{0}/f32.npy', (np.arange(12, dtype=np.float32).reshape(4, 3) * 0.25))\nnp.save('{0}/f64.npy', np.asfortranarray(np.arange(12, dtype=np.float64).reshape(4, 3) * 0.25))\n",
            dir.path().display()
        );
        let ok = std::process::Command::new("python3").arg("-c").arg(&script).status().map(|s| s.success()).unwrap_or(false);
        if !ok {
            eprintln!("python3 with numpy not available: skipped");
            return;
        }
        let want: Vec<Vec<f32>> = (0..4).map(|r| (0..3).map(|c| (r * 3 + c) as f32 * 0.25).collect()).collect();
        assert_eq!(scene_from_npy(&dir.path().join("f32.npy")).unwrap(), want);
        assert_eq!(scene_from_npy(&dir.path().join("f64.npy")).unwrap(), want);
    }
}
