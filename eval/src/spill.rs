//! Per-frame errors parked on disk while an evaluation streams, so that memory does not grow
//! with the number of frames scored: an unnamed temporary file (gone when the last handle
//! drops, and after a crash) of little-endian f64, appended sequence after sequence and read
//! back in blocks when `errors.parquet` is written.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::os::unix::fs::FileExt;
use std::sync::{Arc, Mutex};

/// An append-only file of f64 values.
pub struct ErrorSpill {
    state: Mutex<SpillState>,
}

struct SpillState {
    writer: BufWriter<File>,
    /// Values appended so far.
    len: u64,
}

impl std::fmt::Debug for ErrorSpill {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ErrorSpill")
    }
}

fn poisoned() -> std::io::Error {
    std::io::Error::other("the error spill's lock is poisoned")
}

impl ErrorSpill {
    /// A new, empty spill in the system's temporary directory.
    pub fn new() -> std::io::Result<Arc<ErrorSpill>> {
        let file = tempfile::tempfile()?;
        Ok(Arc::new(ErrorSpill {
            state: Mutex::new(SpillState {
                writer: BufWriter::with_capacity(1 << 16, file),
                len: 0,
            }),
        }))
    }

    /// Append `values`; returns the index of the first.
    pub(crate) fn append(&self, values: &[f64]) -> std::io::Result<u64> {
        let mut s = self.state.lock().map_err(|_| poisoned())?;
        let at = s.len;
        for v in values {
            s.writer.write_all(&v.to_le_bytes())?;
        }
        s.len += values.len() as u64;
        Ok(at)
    }

    /// Fill `out` with the values from index `at` on.
    pub(crate) fn read(&self, at: u64, out: &mut [f64]) -> std::io::Result<()> {
        let mut s = self.state.lock().map_err(|_| poisoned())?;
        if at + out.len() as u64 > s.len {
            return Err(std::io::Error::other(format!(
                "read of {} values at {at} past the spill's {} values",
                out.len(),
                s.len
            )));
        }
        s.writer.flush()?;
        let mut bytes = vec![0u8; out.len() * 8];
        s.writer.get_ref().read_exact_at(&mut bytes, at * 8)?;
        for (o, b) in out.iter_mut().zip(bytes.chunks_exact(8)) {
            *o = f64::from_le_bytes(b.try_into().unwrap_or([0; 8]));
        }
        Ok(())
    }
}

/// One sequence's per-frame per-joint errors (cm, frame-major, NaN where excluded), in memory
/// or in a spill.
#[derive(Clone)]
pub enum ErrorValues {
    Memory(Vec<f64>),
    /// `len` values from index `offset` of `spill`, each multiplied by `scale` when read (the
    /// `you2me` protocol learns its scale only at the sequence's last frame).
    Spilled {
        spill: Arc<ErrorSpill>,
        offset: u64,
        len: usize,
        scale: f64,
    },
}

impl From<Vec<f64>> for ErrorValues {
    fn from(v: Vec<f64>) -> Self {
        ErrorValues::Memory(v)
    }
}

impl ErrorValues {
    pub fn len(&self) -> usize {
        match self {
            ErrorValues::Memory(v) => v.len(),
            ErrorValues::Spilled { len, .. } => *len,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Append values `start..end` to `out`.
    pub fn read_into(&self, start: usize, end: usize, out: &mut Vec<f64>) -> std::io::Result<()> {
        let end = end.min(self.len());
        let start = start.min(end);
        match self {
            ErrorValues::Memory(v) => out.extend_from_slice(&v[start..end]),
            ErrorValues::Spilled {
                spill,
                offset,
                scale,
                ..
            } => {
                let from = out.len();
                out.resize(from + end - start, 0.0);
                spill.read(offset + start as u64, &mut out[from..])?;
                if *scale != 1.0 {
                    for v in &mut out[from..] {
                        *v *= *scale;
                    }
                }
            }
        }
        Ok(())
    }

    /// Every value.
    pub fn to_vec(&self) -> std::io::Result<Vec<f64>> {
        let mut out = Vec::with_capacity(self.len());
        self.read_into(0, self.len(), &mut out)?;
        Ok(out)
    }

    /// Value `i`, if in range and readable.
    pub fn get(&self, i: usize) -> Option<f64> {
        match self {
            ErrorValues::Memory(v) => v.get(i).copied(),
            _ => {
                let mut out = Vec::with_capacity(1);
                self.read_into(i, i + 1, &mut out).ok()?;
                out.first().copied()
            }
        }
    }
}

impl std::fmt::Debug for ErrorValues {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ErrorValues::Memory(v) => write!(f, "Memory({} values)", v.len()),
            ErrorValues::Spilled {
                offset, len, scale, ..
            } => write!(f, "Spilled({len} values at {offset}, scale {scale})"),
        }
    }
}

/// Equal values (NaN unequal, as for a `Vec<f64>`), wherever they are kept.
impl PartialEq for ErrorValues {
    fn eq(&self, other: &Self) -> bool {
        match (self.to_vec(), other.to_vec()) {
            (Ok(a), Ok(b)) => a == b,
            _ => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spilled_values_read_back_in_any_range_and_scaled() {
        let spill = ErrorSpill::new().unwrap();
        let a: Vec<f64> = (0..1000).map(|i| i as f64 * 0.5).collect();
        let b = vec![f64::NAN, 2.0, 3.0];
        let at_a = spill.append(&a).unwrap();
        let at_b = spill.append(&b).unwrap();
        assert_eq!((at_a, at_b), (0, 1000));
        let va = ErrorValues::Spilled {
            spill: spill.clone(),
            offset: at_a,
            len: a.len(),
            scale: 1.0,
        };
        let vb = ErrorValues::Spilled {
            spill: spill.clone(),
            offset: at_b,
            len: 3,
            scale: 2.5,
        };
        assert_eq!(va.to_vec().unwrap(), a);
        let mut part = vec![-1.0];
        va.read_into(10, 20, &mut part).unwrap();
        assert_eq!(part[1..], a[10..20]);
        assert_eq!(part[0], -1.0);
        let got = vb.to_vec().unwrap();
        assert!(got[0].is_nan());
        assert_eq!(&got[1..], &[2.0 * 2.5, 3.0 * 2.5]);
        assert_eq!(vb.get(2), Some(7.5));
        assert_eq!(vb.get(3), None);
        // appending after a read continues where the file ended
        assert_eq!(spill.append(&[9.0]).unwrap(), 1003);
        assert!(spill.read(1003, &mut [0.0; 2]).is_err());
        assert_eq!(ErrorValues::from(a.clone()), va);
    }
}
