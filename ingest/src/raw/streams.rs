//! Skeleton streams on their own clock: CSV cursors, interpolation onto the video's frame times,
//! the camera's rotation rates.

use super::*;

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
