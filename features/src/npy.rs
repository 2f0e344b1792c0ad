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
    let i = header
        .find(&pat_s)
        .map(|i| i + pat_s.len())
        .or_else(|| header.find(&pat_d).map(|i| i + pat_d.len()))?;
    let rest = header[i..].trim_start().strip_prefix(':')?.trim_start();
    Some(rest)
}

/// Bytes of the fixed part before the header dict (version 2.0 and later; 1.0 has 10).
const PREFIX_MAX: usize = 12;
/// Longest header dict accepted (numpy writes under 100 bytes padded to 64 or 4096): a
/// corrupt length must not size an allocation.
const HEADER_MAX: usize = 1 << 20;

/// An opened `.npy` of `frames x D` (or 1-D: `D`, one frame) float32 or float64 values,
/// little or big endian, C or Fortran order, read one row at a time: a C-order file (what
/// `np.save` writes) is never held in memory, each row is read where it lies when asked for.
/// A Fortran-order file spreads each row over the whole file (one value per column), so its
/// rows are read [`FORTRAN_BLOCK_ROWS`] at a time: one read per column, one block in memory.
#[derive(Debug)]
pub struct NpyRows {
    path: std::path::PathBuf,
    rows: usize,
    cols: usize,
    size: usize,
    big: bool,
    /// Byte offset of the data.
    start: u64,
    file: std::sync::Mutex<std::fs::File>,
    /// Fortran order: the block of rows read last.
    fortran: Option<std::sync::Mutex<RowBlock>>,
}

/// Rows of a Fortran-order file read together.
pub const FORTRAN_BLOCK_ROWS: usize = 1024;

/// Rows `first .. first + rows.len()` of a Fortran-order file.
#[derive(Debug, Default)]
struct RowBlock {
    first: usize,
    rows: Vec<Vec<f32>>,
}

impl NpyRows {
    /// Parse the header and check that the file holds exactly the data the shape needs.
    pub fn open(path: &Path) -> Result<NpyRows, FeatureError> {
        use std::io::Read;
        let io = |source| FeatureError::Io {
            path: path.to_path_buf(),
            source,
        };
        let mut file = std::fs::File::open(path).map_err(io)?;
        let file_len = file.metadata().map_err(io)?.len();
        let mut prefix = Vec::with_capacity(PREFIX_MAX);
        (&mut file)
            .take(PREFIX_MAX as u64)
            .read_to_end(&mut prefix)
            .map_err(io)?;
        if prefix.len() < 10 || &prefix[..6] != b"\x93NUMPY" {
            return Err(bad(path, "not a .npy file (no \\x93NUMPY magic)"));
        }
        let (hlen, start): (usize, usize) = match prefix[6] {
            1 => (u16::from_le_bytes([prefix[8], prefix[9]]) as usize, 10),
            2 | 3 => {
                if prefix.len() < 12 {
                    return Err(bad(path, "truncated header"));
                }
                (
                    u32::from_le_bytes([prefix[8], prefix[9], prefix[10], prefix[11]]) as usize,
                    12,
                )
            }
            v => return Err(bad(path, format!("unsupported .npy version {v}"))),
        };
        let end = start + hlen;
        if hlen > HEADER_MAX || end as u64 > file_len {
            return Err(bad(path, "header longer than the file"));
        }
        let mut header = prefix.get(start..).unwrap_or(&[]).to_vec();
        header.truncate(hlen);
        (&mut file)
            .take((hlen - header.len()) as u64)
            .read_to_end(&mut header)
            .map_err(io)?;
        if header.len() != hlen {
            return Err(bad(path, "header longer than the file"));
        }
        let header = std::str::from_utf8(&header).map_err(|_| bad(path, "header is not text"))?;
        let descr = field(header, "descr").ok_or_else(|| bad(path, "header has no 'descr'"))?;
        let descr = descr.trim_start_matches(['\'', '"']);
        let descr: String = descr
            .chars()
            .take_while(|c| *c != '\'' && *c != '"')
            .collect();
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
        let shape_txt = field(header, "shape")
            .and_then(|v| v.strip_prefix('('))
            .and_then(|v| v.split(')').next())
            .ok_or_else(|| bad(path, "header has no 'shape' tuple"))?;
        let dims: Vec<usize> = shape_txt
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(|s| {
                s.trim_end_matches('L')
                    .parse::<usize>()
                    .map_err(|_| bad(path, format!("shape entry `{s}` is not a size")))
            })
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
        let need = rows
            .checked_mul(cols)
            .and_then(|n| n.checked_mul(size))
            .ok_or_else(|| bad(path, "shape overflows"))?;
        let have = file_len - end as u64;
        if have != need as u64 {
            return Err(bad(path, format!("shape {rows}x{cols} of {size}-byte floats needs {need} data bytes, file has {have}")));
        }
        let fortran = fortran.then(|| std::sync::Mutex::new(RowBlock::default()));
        Ok(NpyRows {
            path: path.to_path_buf(),
            rows,
            cols,
            size,
            big,
            start: end as u64,
            file: std::sync::Mutex::new(file),
            fortran,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Frames (rows) in the file.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Numbers per frame.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// The whole matrix as float64, row-major (a Fortran-order file transposed), at full
    /// precision; an error names the file and the row of a non-finite value.
    pub fn matrix_f64(&self) -> Result<Vec<f64>, FeatureError> {
        let mut bytes = vec![0u8; self.rows * self.cols * self.size];
        self.with_file(|f| {
            use std::io::{Read, Seek, SeekFrom};
            f.seek(SeekFrom::Start(self.start))?;
            f.read_exact(&mut bytes)
        })?;
        let stored: Vec<f64> = bytes
            .chunks_exact(self.size)
            .map(|b| match (self.size, self.big) {
                (4, false) => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
                (4, true) => f32::from_be_bytes([b[0], b[1], b[2], b[3]]) as f64,
                (_, false) => f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]),
                (_, true) => f64::from_be_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]),
            })
            .collect();
        let (rows, cols) = (self.rows, self.cols);
        let out = if self.fortran.is_some() {
            (0..rows * cols)
                .map(|i| stored[(i % cols) * rows + i / cols])
                .collect()
        } else {
            stored
        };
        match out.iter().position(|x| !x.is_finite()) {
            Some(i) => Err(FeatureError::Frame {
                path: self.path.clone(),
                frame: i / cols + 1,
                message: format!("value {} is not finite", i % cols + 1),
            }),
            None => Ok(out),
        }
    }

    /// Row `index` (0-based); an error names the file and the frame of a non-finite value.
    pub fn row(&self, index: usize) -> Result<Vec<f32>, FeatureError> {
        if index >= self.rows {
            return Err(FeatureError::Frame {
                path: self.path.clone(),
                frame: index + 1,
                message: format!("past the file's {} rows", self.rows),
            });
        }
        if let Some(block) = &self.fortran {
            let mut block = block.lock().unwrap_or_else(|e| e.into_inner());
            if !(block.first..block.first + block.rows.len()).contains(&index) {
                *block = self.fortran_block(index / FORTRAN_BLOCK_ROWS * FORTRAN_BLOCK_ROWS)?;
            }
            let row = block.rows[index - block.first].clone();
            return self.checked(index, row);
        }
        let width = self.cols * self.size;
        let mut bytes = vec![0u8; width];
        self.with_file(|f| {
            use std::io::{Read, Seek, SeekFrom};
            f.seek(SeekFrom::Start(self.start + (index * width) as u64))?;
            f.read_exact(&mut bytes)
        })?;
        let row = (0..self.cols).map(|c| self.value(&bytes, c)).collect();
        self.checked(index, row)
    }

    /// Rows `first ..` (up to [`FORTRAN_BLOCK_ROWS`]) of a Fortran-order file: the stretch of
    /// each column that holds them.
    fn fortran_block(&self, first: usize) -> Result<RowBlock, FeatureError> {
        let n = FORTRAN_BLOCK_ROWS.min(self.rows - first);
        let mut rows = vec![Vec::with_capacity(self.cols); n];
        let mut bytes = vec![0u8; n * self.size];
        for c in 0..self.cols {
            self.with_file(|f| {
                use std::io::{Read, Seek, SeekFrom};
                f.seek(SeekFrom::Start(
                    self.start + ((c * self.rows + first) * self.size) as u64,
                ))?;
                f.read_exact(&mut bytes)
            })?;
            for (r, row) in rows.iter_mut().enumerate() {
                row.push(self.value(&bytes, r));
            }
        }
        Ok(RowBlock { first, rows })
    }

    fn with_file<T>(
        &self,
        read: impl FnOnce(&mut std::fs::File) -> std::io::Result<T>,
    ) -> Result<T, FeatureError> {
        let mut f = self.file.lock().unwrap_or_else(|e| e.into_inner());
        read(&mut f).map_err(|source| FeatureError::Io {
            path: self.path.clone(),
            source,
        })
    }

    /// Value `i` of `data` (values of this file's type).
    fn value(&self, data: &[u8], i: usize) -> f32 {
        let b = &data[i * self.size..(i + 1) * self.size];
        if self.size == 4 {
            let a = [b[0], b[1], b[2], b[3]];
            if self.big {
                f32::from_be_bytes(a)
            } else {
                f32::from_le_bytes(a)
            }
        } else {
            let a = [b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]];
            (if self.big {
                f64::from_be_bytes(a)
            } else {
                f64::from_le_bytes(a)
            }) as f32
        }
    }

    fn checked(&self, r: usize, row: Vec<f32>) -> Result<Vec<f32>, FeatureError> {
        match row.iter().position(|x| !x.is_finite()) {
            Some(c) => Err(FeatureError::Frame {
                path: self.path.clone(),
                frame: r + 1,
                message: format!("value {} is not finite", c + 1),
            }),
            None => Ok(row),
        }
    }
}

/// Every row of a `.npy` (see [`NpyRows`]).
pub fn scene_from_npy(path: &Path) -> Result<Vec<Vec<f32>>, FeatureError> {
    let npy = NpyRows::open(path)?;
    (0..npy.rows()).map(|r| npy.row(r)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_npy(path: &Path, descr: &str, fortran: bool, shape: &str, data: &[u8]) {
        let mut h = format!(
            "{{'descr': '{descr}', 'fortran_order': {}, 'shape': {shape}, }}",
            if fortran { "True" } else { "False" }
        );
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
        write_npy(
            &p,
            "<f4",
            false,
            "(2, 3)",
            &v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<_>>(),
        );
        assert_eq!(
            scene_from_npy(&p).unwrap(),
            vec![vec![0.0, 0.5, 1.0], vec![1.5, 2.0, 2.5]]
        );
        // Fortran order, big-endian float64: column-major data
        let col: Vec<f64> = vec![0.0, 1.5, 0.5, 2.0, 1.0, 2.5];
        write_npy(
            &p,
            ">f8",
            true,
            "(2, 3)",
            &col.iter().flat_map(|x| x.to_be_bytes()).collect::<Vec<_>>(),
        );
        assert_eq!(
            scene_from_npy(&p).unwrap(),
            vec![vec![0.0, 0.5, 1.0], vec![1.5, 2.0, 2.5]]
        );
        write_npy(&p, "<i8", false, "(2, 3)", &[0u8; 48]);
        assert!(scene_from_npy(&p)
            .unwrap_err()
            .to_string()
            .contains("a.npy"));
        write_npy(&p, "<f4", false, "(2, 3)", &[0u8; 20]);
        assert!(scene_from_npy(&p).is_err());
        std::fs::write(&p, b"garbage").unwrap();
        assert!(scene_from_npy(&p).is_err());
        // fuzzer finds: a shape whose byte count overflows, and a huge row count of width 0
        write_npy(&p, "<f8", false, "(4, 6666666666666666666)", &[0u8; 8]);
        assert!(scene_from_npy(&p)
            .unwrap_err()
            .to_string()
            .contains("overflows"));
        write_npy(&p, "<f4", false, "(6666666666666666666, 0)", &[]);
        assert!(scene_from_npy(&p)
            .unwrap_err()
            .to_string()
            .contains("no feature"));
    }

    #[test]
    fn rows_are_read_where_they_lie_and_a_bad_one_names_its_frame() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.npy");
        let mut v: Vec<f32> = (0..40).map(|i| i as f32).collect();
        v[27] = f32::NAN;
        write_npy(
            &p,
            "<f4",
            false,
            "(10, 4)",
            &v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<_>>(),
        );
        let npy = NpyRows::open(&p).unwrap();
        assert_eq!((npy.rows(), npy.cols()), (10, 4));
        // in any order, without reading the rest
        assert_eq!(npy.row(9).unwrap(), vec![36.0, 37.0, 38.0, 39.0]);
        assert_eq!(npy.row(0).unwrap(), vec![0.0, 1.0, 2.0, 3.0]);
        let err = npy.row(6).unwrap_err().to_string();
        assert!(
            err.contains("s.npy") && err.contains("frame 7: value 4 is not finite"),
            "{err}"
        );
        assert!(npy
            .row(10)
            .unwrap_err()
            .to_string()
            .contains("past the file's 10 rows"));
        assert!(scene_from_npy(&p)
            .unwrap_err()
            .to_string()
            .contains("frame 7"));
        // version 2.0 headers too
        let mut b = std::fs::read(&p).unwrap();
        let hlen = u16::from_le_bytes([b[8], b[9]]) as u32;
        b[6] = 2;
        b.splice(8..10, (hlen + 2).to_le_bytes());
        b.splice(12 + hlen as usize - 1..12 + hlen as usize - 1, [b' ', b' ']);
        std::fs::write(&p, &b).unwrap();
        assert_eq!(
            NpyRows::open(&p).unwrap().row(1).unwrap(),
            vec![4.0, 5.0, 6.0, 7.0]
        );
    }

    #[test]
    fn fortran_rows_come_in_blocks_across_block_boundaries() {
        let dir = tempfile::tempdir().unwrap();
        let (rows, cols) = (2 * FORTRAN_BLOCK_ROWS + 452, 3);
        let value = |r: usize, c: usize| (r * 10 + c) as f32 * 0.5;
        let c_path = dir.path().join("c.npy");
        let f_path = dir.path().join("f.npy");
        let shape = format!("({rows}, {cols})");
        let c_data: Vec<u8> = (0..rows)
            .flat_map(|r| (0..cols).map(move |c| value(r, c)))
            .flat_map(f32::to_le_bytes)
            .collect();
        let mut f_values: Vec<f32> = (0..cols)
            .flat_map(|c| (0..rows).map(move |r| value(r, c)))
            .collect();
        write_npy(&c_path, "<f4", false, &shape, &c_data);
        write_npy(
            &f_path,
            "<f4",
            true,
            &shape,
            &f_values
                .iter()
                .flat_map(|x| x.to_le_bytes())
                .collect::<Vec<_>>(),
        );
        let (c, f) = (
            NpyRows::open(&c_path).unwrap(),
            NpyRows::open(&f_path).unwrap(),
        );
        for r in [0, 1023, 1024, 2047, 2048, rows - 1, 5, 2100, 3, 1500] {
            assert_eq!(f.row(r).unwrap(), c.row(r).unwrap(), "row {r}");
        }
        assert_eq!(
            scene_from_npy(&f_path).unwrap(),
            scene_from_npy(&c_path).unwrap()
        );
        // a NaN in column 2 of row 2100 names frame 2101, and only when that row is read
        f_values[2 * rows + 2100] = f32::NAN;
        write_npy(
            &f_path,
            "<f4",
            true,
            &shape,
            &f_values
                .iter()
                .flat_map(|x| x.to_le_bytes())
                .collect::<Vec<_>>(),
        );
        let f = NpyRows::open(&f_path).unwrap();
        assert_eq!(f.row(2099).unwrap(), c.row(2099).unwrap());
        let err = f.row(2100).unwrap_err().to_string();
        assert!(
            err.contains("f.npy") && err.contains("frame 2101: value 3 is not finite"),
            "{err}"
        );
    }

    #[test]
    fn numpy_written_files_if_python_has_numpy() {
        let dir = tempfile::tempdir().unwrap();
        let script = format!(
            "import numpy as np\nnp.save('{0}/f32.npy', (np.arange(12, dtype=np.float32).reshape(4, 3) * 0.25))\nnp.save('{0}/f64.npy', np.asfortranarray(np.arange(12, dtype=np.float64).reshape(4, 3) * 0.25))\n",
            dir.path().display()
        );
        let ok = std::process::Command::new("python3")
            .arg("-c")
            .arg(&script)
            .status()
            .map(|s| s.success())
            .unwrap_or(false);
        if !ok {
            eprintln!("python3 with numpy not available: skipped");
            return;
        }
        let want: Vec<Vec<f32>> = (0..4)
            .map(|r| (0..3).map(|c| (r * 3 + c) as f32 * 0.25).collect())
            .collect();
        assert_eq!(scene_from_npy(&dir.path().join("f32.npy")).unwrap(), want);
        assert_eq!(scene_from_npy(&dir.path().join("f64.npy")).unwrap(), want);
    }
}
