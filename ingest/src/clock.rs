//! Streams sampled on their own clock (skeletons, HD poses), brought to the video's frame
//! times: linear interpolation between the samples around a time, nothing across a gap.

use crate::error::Result;

/// `Stream::at`'s rule on samples fetched by index, for the readers that do not hold their
/// rows: linear interpolation at `q` between the samples around it, `row(i)` read only when
/// it is needed; `None` outside the stream or across a gap. Columns in `min_cols` take the
/// smaller neighbour.
pub(crate) fn interpolate_fetched(
    times: &[f64],
    max_gap: f64,
    q: f64,
    min_cols: &[usize],
    mut row: impl FnMut(usize) -> Result<Vec<f64>>,
) -> Result<Option<Vec<f64>>> {
    let n = times.len();
    if n < 2 || !(q >= times[0] && q <= times[n - 1]) {
        return Ok(None);
    }
    let j = times.partition_point(|&t| t < q);
    if times[j] == q {
        return row(j).map(Some);
    }
    let (t0, t1) = (times[j - 1], times[j]);
    if t1 - t0 > max_gap {
        return Ok(None);
    }
    let (a, b) = (row(j - 1)?, row(j)?);
    Ok(interpolate(t0, &a, t1, &b, q, max_gap, min_cols))
}

/// A skeleton stream on its own clock, held: sample times (s) and rows of numbers per sample.
/// The readers that do not hold their samples ([`CsvStream`], `hdpose::BodyStream`,
/// `spilled::SpilledStream`) are tested against its answers.
#[cfg(test)]
pub(crate) struct Stream {
    times: Vec<f64>,
    rows: Vec<Vec<f64>>,
    max_gap: f64,
}

/// The longest interval between two samples that is interpolated across: 2.5 times the
/// median interval (upper median), so that a dropout is a gap, not a long straight line.
pub(crate) fn max_gap_of(times: &[f64]) -> f64 {
    let mut d: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
    d.sort_by(f64::total_cmp);
    2.5 * d.get(d.len() / 2).copied().unwrap_or(1.0)
}

/// Linear interpolation between samples `(t0, a)` and `(t1, b)` at `q`, t0 < q < t1 (the rule
/// of `Stream::at`).
pub(crate) fn interpolate(
    t0: f64,
    a: &[f64],
    t1: f64,
    b: &[f64],
    q: f64,
    max_gap: f64,
    min_cols: &[usize],
) -> Option<Vec<f64>> {
    if t1 - t0 > max_gap {
        return None;
    }
    let s = if t1 > t0 { (q - t0) / (t1 - t0) } else { 0.0 };
    let mut out: Vec<f64> = a.iter().zip(b).map(|(x, y)| x + s * (y - x)).collect();
    for &c in min_cols {
        out[c] = a[c].min(b[c]);
    }
    Some(out)
}

#[cfg(test)]
impl Stream {
    pub(crate) fn new(times: Vec<f64>, rows: Vec<Vec<f64>>) -> Stream {
        let max_gap = max_gap_of(&times);
        Stream {
            times,
            rows,
            max_gap,
        }
    }

    /// Linear interpolation at `q`; `None` outside the stream or across a gap. Columns listed
    /// in `min_cols` take the smaller neighbour instead (confidences: -1 marks invalid).
    pub(crate) fn at(&self, q: f64, min_cols: &[usize]) -> Option<Vec<f64>> {
        let n = self.times.len();
        if n < 2 || !(q >= self.times[0] && q <= self.times[n - 1]) {
            return None;
        }
        // first sample at or after q; a query on a sample takes it as it is
        let j = self.times.partition_point(|&t| t < q);
        if self.times[j] == q {
            return Some(self.rows[j].clone());
        }
        interpolate(
            self.times[j - 1],
            &self.rows[j - 1],
            self.times[j],
            &self.rows[j],
            q,
            self.max_gap,
            min_cols,
        )
    }
}
