//! A skeleton stream whose rows wait in a temporary file. A ROS 2 bag's skeleton messages
//! come in the first pass over the bag, interleaved with the images, and are interpolated at
//! the image times in the second; in between, memory holds each sample's time (the stream's
//! index, 8 bytes a sample) and the poses lie on disk, 8 bytes a number.

use crate::clock::{interpolate_fetched, max_gap_of};
use crate::error::{IngestError, Result};
use std::cell::RefCell;
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::Path;

/// What errors name: the file has no name of its own.
const SPILL: &str = "<temporary skeleton file>";

fn spill_err(e: std::io::Error) -> IngestError {
    IngestError::io(Path::new(SPILL), e)
}

/// Takes a stream's samples in time order.
pub(crate) struct SpillBuilder {
    width: usize,
    times: Vec<f64>,
    out: BufWriter<std::fs::File>,
}

impl SpillBuilder {
    /// A stream of rows of `width` numbers.
    pub(crate) fn new(width: usize) -> Result<SpillBuilder> {
        Ok(SpillBuilder {
            width,
            times: Vec::new(),
            out: BufWriter::new(tempfile::tempfile().map_err(spill_err)?),
        })
    }

    pub(crate) fn push(&mut self, t: f64, row: &[f64]) -> Result<()> {
        if row.len() != self.width {
            return Err(IngestError::parse(
                SPILL,
                format!(
                    "internal: a row of {} numbers in a stream of {}",
                    row.len(),
                    self.width
                ),
            ));
        }
        for v in row {
            self.out.write_all(&v.to_le_bytes()).map_err(spill_err)?;
        }
        self.times.push(t);
        Ok(())
    }

    pub(crate) fn finish(self) -> Result<SpilledStream> {
        let file = self
            .out
            .into_inner()
            .map_err(|e| spill_err(e.into_error()))?;
        Ok(SpilledStream {
            max_gap: max_gap_of(&self.times),
            times: self.times,
            width: self.width,
            file: RefCell::new(file),
            recent: RefCell::new(Vec::new()),
        })
    }
}

/// Answers as `raw::Stream::at` does on the samples held, reading the two rows
/// around each query from the file (the last two read are kept: queries come in time order).
pub(crate) struct SpilledStream {
    times: Vec<f64>,
    width: usize,
    max_gap: f64,
    file: RefCell<std::fs::File>,
    recent: RefCell<Vec<(usize, Vec<f64>)>>,
}

impl SpilledStream {
    /// A stream without samples: every query is outside it.
    pub(crate) fn empty() -> Result<SpilledStream> {
        SpillBuilder::new(0)?.finish()
    }

    fn row(&self, i: usize) -> Result<Vec<f64>> {
        if let Some((_, r)) = self.recent.borrow().iter().find(|(j, _)| *j == i) {
            return Ok(r.clone());
        }
        let mut bytes = vec![0u8; self.width * 8];
        {
            let mut f = self.file.borrow_mut();
            f.seek(SeekFrom::Start((i * self.width * 8) as u64))
                .map_err(spill_err)?;
            f.read_exact(&mut bytes).map_err(spill_err)?;
        }
        let row: Vec<f64> = bytes
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
            .collect();
        let mut recent = self.recent.borrow_mut();
        if recent.len() == 2 {
            recent.remove(0);
        }
        recent.push((i, row.clone()));
        Ok(row)
    }

    /// Linear interpolation at `q`; `None` outside the stream or across a gap.
    pub(crate) fn at(&self, q: f64, min_cols: &[usize]) -> Result<Option<Vec<f64>>> {
        interpolate_fetched(&self.times, self.max_gap, q, min_cols, |i| self.row(i))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::Stream;

    #[test]
    fn a_spilled_stream_answers_as_the_held_samples() {
        // 30 Hz with jitter and a dropout between 2.0 s and 2.5 s
        let times: Vec<f64> = (0..120)
            .map(|i| i as f64 / 30.0 + 0.001 * ((i * 7) % 5) as f64)
            .filter(|t| !(2.0..2.5).contains(t))
            .collect();
        let rows: Vec<Vec<f64>> = times
            .iter()
            .map(|t| (0..6).map(|c| (t * (c + 1) as f64).sin()).collect())
            .collect();
        let mut b = SpillBuilder::new(6).unwrap();
        for (t, r) in times.iter().zip(&rows) {
            b.push(*t, r).unwrap();
        }
        let spilled = b.finish().unwrap();
        let held = Stream::new(times.clone(), rows);
        let mut queries: Vec<f64> = (0..500).map(|i| -0.05 + i as f64 * 0.00813).collect();
        queries.extend(times.iter().copied());
        queries.push(1.0); // back in time
        for q in queries {
            assert_eq!(spilled.at(q, &[2]).unwrap(), held.at(q, &[2]), "at {q}");
        }
        assert!(SpillBuilder::new(6).unwrap().push(0.0, &[1.0]).is_err());
        assert_eq!(SpilledStream::empty().unwrap().at(0.0, &[]).unwrap(), None);
    }
}
