//! Skeleton streams on their own clock: CSV cursors, interpolation onto the video's frame times, the camera's rotation rates.

use super::*;

pub(crate) fn feature_err(path: &Path, e: FeatureError) -> IngestError {
    match e {
        FeatureError::Io { path, source } => IngestError::io(path, source),
        FeatureError::Parse {
            path,
            line,
            message,
        } => IngestError::parse_line(path, line, message),
        FeatureError::Frame {
            path,
            frame,
            message,
        } => IngestError::parse(path, format!("frame {frame}: {message}")),
        other => IngestError::parse(path, other.to_string()),
    }
}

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

/// A Kinect skeleton CSV interpolated like a `Stream` without holding it: the first pass
/// keeps the first and last sample times and the gap rule; queries in increasing time walk a
/// reader forward holding two samples, and a query earlier than the last one reopens the file.
/// Every answer is the one `Stream::at` gives on the whole file.
pub(crate) struct CsvStream {
    path: PathBuf,
    first: f64,
    last: f64,
    samples: usize,
    max_gap: f64,
    state: std::cell::RefCell<CsvCursor>,
}

#[derive(Default)]
pub(crate) struct CsvCursor {
    reader: Option<you2me_features::KinectCsv>,
    /// The latest sample before the last query, and the first at or after it.
    before: Option<(f64, Vec<f64>)>,
    after: Option<(f64, Vec<f64>)>,
    last_query: f64,
}

pub(crate) fn kinect_row(s: &you2me_features::KinectSample) -> Vec<f64> {
    s.joints.iter().flatten().copied().collect()
}

impl CsvStream {
    /// `times`: every sample's time, from a first pass over the file.
    pub(crate) fn new(path: &Path, times: &[f64]) -> CsvStream {
        CsvStream {
            path: path.to_path_buf(),
            first: times.first().copied().unwrap_or(f64::NAN),
            last: times.last().copied().unwrap_or(f64::NAN),
            samples: times.len(),
            max_gap: max_gap_of(times),
            state: std::cell::RefCell::new(CsvCursor {
                last_query: f64::INFINITY,
                ..Default::default()
            }),
        }
    }

    /// As `Stream::at` (Kinect rows have no confidence columns).
    pub(crate) fn at(&self, q: f64) -> Result<Option<Vec<f64>>> {
        if self.samples < 2 || !(q >= self.first && q <= self.last) {
            return Ok(None);
        }
        let mut c = self.state.borrow_mut();
        if q < c.last_query {
            *c = CsvCursor {
                reader: Some(
                    you2me_features::KinectCsv::open(&self.path)
                        .map_err(|e| feature_err(&self.path, e))?,
                ),
                ..Default::default()
            };
        }
        c.last_query = q;
        // walk on until the first sample at or after q
        while c.after.as_ref().is_none_or(|(t, _)| *t < q) {
            let next =
                match c.reader.as_mut().and_then(|r| r.next()) {
                    Some(s) => s.map_err(|e| feature_err(&self.path, e))?,
                    None => return Err(IngestError::parse(
                        &self.path,
                        "the file changed while it was read: it ends before its last sample time",
                    )),
                };
            c.before = c.after.take();
            c.after = Some((next.t_s, kinect_row(&next)));
        }
        let Some((t1, b)) = c.after.as_ref() else {
            return Err(IngestError::parse(
                &self.path,
                "internal: the reader stopped before the query time",
            ));
        };
        if *t1 == q {
            return Ok(Some(b.clone()));
        }
        match &c.before {
            Some((t0, a)) => Ok(interpolate(*t0, a, *t1, b, q, self.max_gap, &[])),
            None => Err(IngestError::parse(
                &self.path,
                "the file changed while it was read: its first sample moved",
            )),
        }
    }
}

/// The camera rotation (yaw, pitch, roll) per frame from the video's pairwise homographies,
/// each frame's stack built and dropped in turn.
pub(crate) fn camera_rotation_rates(
    video: &Path,
    pairs: &[[f64; 9]],
    frames: usize,
) -> Result<Vec<[f64; 3]>> {
    (0..frames)
        .map(|i| {
            you2me_features::rotation_rate_of_stack(
                i,
                &you2me_features::stack_from_pairs(pairs, i + 1),
                NOMINAL_F100,
            )
            .map_err(|e| feature_err(video, e))
        })
        .collect()
}
