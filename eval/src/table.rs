//! The per-frame, per-joint error table (`errors.parquet` beside `metrics.json`).
//!
//! Columns: method, protocol, capture, sequence, activity (strings), frame (u32, 1-based),
//! joint (name), part (`upper` / `lower`), error_cm (f64, null where the joint-frame was
//! excluded: NaN in `you2me`, invalid or the origin joint in `clean`). One row per joint and
//! frame of every scored sequence, so `rows = sum(frames * joints)`.

use crate::spill::ErrorValues;
use crate::{EvalError, Protocol};
use polars::prelude::*;
use std::path::Path;
use you2me_core::{Activity, Capture};

/// Errors of one sequence, frame-major: `errors_cm[(frame - 1) * joints + joint]`.
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceErrors {
    pub capture: Capture,
    pub sequence: String,
    pub activity: Activity,
    pub joints: usize,
    /// cm; NaN where excluded (in memory, or parked on disk by a streaming evaluation).
    pub errors_cm: ErrorValues,
}

impl SequenceErrors {
    pub fn frames(&self) -> usize {
        self.errors_cm.len().checked_div(self.joints).unwrap_or(0)
    }
    /// Error of `joint` (0-based) in `frame` (1-based); `None` when out of range or excluded.
    pub fn get(&self, frame: usize, joint: usize) -> Option<f64> {
        if frame == 0 || joint >= self.joints {
            return None;
        }
        let v = self.errors_cm.get((frame - 1) * self.joints + joint)?;
        v.is_finite().then_some(v)
    }
}

/// Rows per Parquet row group (and per block built in memory while writing).
pub const ROW_GROUP_ROWS: usize = 1 << 16;

/// All per-frame per-joint errors of one evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameErrors {
    pub method: String,
    pub protocol: Protocol,
    pub sequences: Vec<SequenceErrors>,
}

impl FrameErrors {
    pub fn rows(&self) -> usize {
        self.sequences.iter().map(|s| s.errors_cm.len()).sum()
    }

    /// The table as a polars DataFrame.
    pub fn to_dataframe(&self) -> PolarsResult<DataFrame> {
        self.rows_dataframe(0, self.rows())
    }

    /// Rows `start..end` of the table (sequence-major, then frame, then joint) as a DataFrame.
    pub fn rows_dataframe(&self, start: usize, end: usize) -> PolarsResult<DataFrame> {
        let end = end.min(self.rows());
        let start = start.min(end);
        let rows = end - start;
        // Whole sequences before `start` are stepped over, not iterated row by row.
        let (mut first, mut offset) = (0, start);
        while first < self.sequences.len() && offset >= self.sequences[first].errors_cm.len() {
            offset -= self.sequences[first].errors_cm.len();
            first += 1;
        }
        // The error values of the range, read sequence by sequence (from memory or the spill).
        let mut values = Vec::with_capacity(rows);
        {
            let (mut seq, mut from) = (first, offset);
            while values.len() < rows && seq < self.sequences.len() {
                let s = &self.sequences[seq];
                let take = (s.errors_cm.len() - from).min(rows - values.len());
                s.errors_cm
                    .read_into(from, from + take, &mut values)
                    .map_err(|e| {
                        PolarsError::ComputeError(
                            format!("reading the per-frame errors of {}: {e}", s.sequence).into(),
                        )
                    })?;
                seq += 1;
                from = 0;
            }
        }
        // (sequence, index into its errors) of every row in the range
        let cells = || {
            self.sequences[first..]
                .iter()
                .flat_map(|s| (0..s.errors_cm.len()).map(move |i| (s, i)))
                .skip(offset)
                .take(rows)
        };
        let str_col = |name: &str, per_seq: &dyn Fn(&SequenceErrors) -> &str| -> Column {
            StringChunked::from_iter_values(name.into(), cells().map(|(s, _)| per_seq(s)))
                .into_column()
        };
        let frame = UInt32Chunked::from_iter_values(
            "frame".into(),
            cells().map(|(s, i)| (i / s.joints.max(1)) as u32 + 1),
        );
        let joint = StringChunked::from_iter_values(
            "joint".into(),
            cells().map(|(s, i)| s.capture.joint_set().names()[i % s.joints.max(1)]),
        );
        let part = StringChunked::from_iter_values(
            "part".into(),
            cells().map(|(s, i)| {
                if s.capture.joint_set().is_upper(i % s.joints.max(1)) {
                    "upper"
                } else {
                    "lower"
                }
            }),
        );
        let error = Float64Chunked::from_iter_options(
            "error_cm".into(),
            values.iter().map(|&e| e.is_finite().then_some(e)),
        );
        DataFrame::new(
            rows,
            vec![
                Column::new_scalar(
                    "method".into(),
                    Scalar::from(PlSmallStr::from(self.method.as_str())),
                    rows,
                ),
                Column::new_scalar(
                    "protocol".into(),
                    Scalar::from(PlSmallStr::from(self.protocol.name())),
                    rows,
                ),
                str_col("capture", &|s| s.capture.name()),
                str_col("sequence", &|s| s.sequence.as_str()),
                str_col("activity", &|s| s.activity.key()),
                frame.into_column(),
                joint.into_column(),
                part.into_column(),
                error.into_column(),
            ],
        )
    }

    /// Write the table as Parquet (zstd) through a temporary file renamed into place.
    pub fn write_parquet(&self, path: &Path) -> Result<(), EvalError> {
        if self
            .sequences
            .iter()
            .any(|s| s.joints == 0 || s.joints != s.capture.joint_set().len())
        {
            return Err(EvalError::Parquet {
                path: path.to_path_buf(),
                message: "a sequence has the wrong joint count".into(),
            });
        }
        let pq = |e: PolarsError| EvalError::Parquet {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let tmp = you2me_core::atomic::temp_path(path);
        let result = (|| -> Result<(), EvalError> {
            let mut file = std::fs::File::create(&tmp).map_err(|e| EvalError::io(&tmp, e))?;
            // One row group at a time, so that memory holds one block of rows, not the table.
            let total = self.rows();
            let schema = self
                .rows_dataframe(0, 0)
                .map_err(pq)?
                .schema()
                .as_ref()
                .clone();
            let mut writer = ParquetWriter::new(&mut file).batched(&schema).map_err(pq)?;
            let mut at = 0;
            while at < total {
                let end = (at + ROW_GROUP_ROWS).min(total);
                let mut block = self.rows_dataframe(at, end).map_err(pq)?;
                block.align_chunks_par();
                writer.write_batch(&block).map_err(pq)?;
                at = end;
            }
            writer.finish().map_err(pq)?;
            drop(writer);
            file.sync_all().map_err(|e| EvalError::io(&tmp, e))?;
            drop(file);
            std::fs::rename(&tmp, path).map_err(|e| EvalError::io(path, e))
        })();
        if result.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        result
    }
}
