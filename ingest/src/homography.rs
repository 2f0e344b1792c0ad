//! Shipped homography files: detection of the layout and re-stacking.
//!
//! * Kinect ships 135-number stacks: `h{K}` is the stack of frame K+2 (15 pairwise matrices,
//!   oldest first, each column-major, H11 = 1).
//! * CMU ships single pairwise matrices (9 numbers, written as 3 text rows, so row-major):
//!   `h{K}` is the motion frame K+1 -> K+2. The stack of frame t is rebuilt from
//!   h{t-16} .. h{t-2}, converted to column-major, identity where no file exists.
//! * Frame 1 always takes 15 identities (the release's convention).

use crate::error::{IngestError, Result};
use crate::numbered::NumberedFiles;
use crate::text;
use std::path::Path;

pub const IDENTITY_COL_MAJOR: [f64; 9] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// 135 numbers per file.
    Stacked,
    /// 9 numbers per file, row-major.
    Pairwise,
}

impl Layout {
    pub fn name(self) -> &'static str {
        match self {
            Layout::Stacked => "stacked-135",
            Layout::Pairwise => "pairwise-9-row-major",
        }
    }
}

/// Stacks per frame (1-based frames 1..=frames) and how many frames had no file.
#[derive(Debug)]
pub struct Stacks {
    pub layout: Option<Layout>,
    pub values: Vec<Vec<f64>>,
    /// Per frame: `shipped` or `identity`.
    pub sources: Vec<&'static str>,
    pub missing: Vec<u32>,
}

fn identity_stack() -> Vec<f64> {
    IDENTITY_COL_MAJOR.repeat(15)
}

fn row_to_col_major(m: &[f64]) -> [f64; 9] {
    [m[0], m[3], m[6], m[1], m[4], m[7], m[2], m[5], m[8]]
}

/// Read `dir/h{K}.txt` for every K and build the per-frame stacks (the whole sequence in
/// memory; [`StackStream`] gives them one frame at a time).
pub fn read_stacks(files: &NumberedFiles, frames: u32) -> Result<Stacks> {
    let mut stream = StackStream::new(files)?;
    let mut values = Vec::with_capacity(frames as usize);
    let mut sources = Vec::with_capacity(frames as usize);
    let mut missing = Vec::new();
    for t in 1..=frames {
        let (v, source) = stream.next_frame()?;
        if source == "identity" && t > 1 {
            missing.push(t);
        }
        values.push(v);
        sources.push(source);
    }
    Ok(Stacks {
        layout: stream.layout,
        values,
        sources,
        missing,
    })
}

/// The layout of a set of homography files, every file checked (counts and values): the first
/// pass of a streaming ingest.
pub fn check_files(files: &NumberedFiles) -> Result<Option<Layout>> {
    let mut layout: Option<Layout> = None;
    for (_, path) in files.iter() {
        let (_, this) = parse(&path)?;
        if let Some(l) = layout {
            if l != this {
                return Err(IngestError::parse(
                    &path,
                    format!("mixes layouts: earlier files are {}", l.name()),
                ));
            }
        }
        layout = Some(this);
    }
    Ok(layout)
}

fn parse(path: &Path) -> Result<(Vec<f64>, Layout)> {
    let v = text::numbers(path)?;
    let layout = match v.len() {
        135 => Layout::Stacked,
        9 => Layout::Pairwise,
        n => {
            return Err(IngestError::parse(
                path,
                format!("expected 135 or 9 numbers, found {n}"),
            ))
        }
    };
    if v.iter().any(|x| !x.is_finite() || x.abs() > 1e6) {
        return Err(IngestError::parse(
            path,
            "non-finite or absurd homography value",
        ));
    }
    Ok((v, layout))
}

/// The stacks of frames 1, 2, ... one at a time, reading each file when its frame comes:
/// memory holds one stack (and, for pairwise files, the last 15 matrices), not the sequence.
pub struct StackStream<'a> {
    files: &'a NumberedFiles,
    pub layout: Option<Layout>,
    /// The next frame (1-based).
    t: u32,
    /// The stack of the previous frame (stacked layout: shifted when a file is missing).
    prev: Vec<f64>,
    /// Pairwise: the column-major matrices of files t-16 .. t-2 for the frame just built.
    window: std::collections::VecDeque<[f64; 9]>,
}

impl<'a> StackStream<'a> {
    /// The layout is every file's ([`check_files`]).
    pub fn new(files: &'a NumberedFiles) -> Result<Self> {
        Ok(Self::with_layout(files, check_files(files)?))
    }

    /// For files whose layout [`check_files`] has already given (each file is still parsed
    /// again when its frame comes).
    pub fn with_layout(files: &'a NumberedFiles, layout: Option<Layout>) -> Self {
        StackStream {
            files,
            layout,
            t: 1,
            prev: identity_stack(),
            window: std::iter::repeat_n(IDENTITY_COL_MAJOR, 15).collect(),
        }
    }

    /// The next frame's stack and its source: `shipped`, or `identity` (frame 1, or no file).
    pub fn next_frame(&mut self) -> Result<(Vec<f64>, &'static str)> {
        let t = self.t;
        self.t += 1;
        if t == 1 {
            return Ok((identity_stack(), "identity"));
        }
        let file = match self.files.get(t - 2) {
            Some(p) => Some(parse(&p)?.0),
            None => None,
        };
        match self.layout {
            Some(Layout::Stacked) | None => {
                let (v, source) = match file {
                    Some(v) => (v, "shipped"),
                    None => {
                        // Shift the previous stack and append identity, as derivatives do.
                        let mut next = self.prev[9..].to_vec();
                        next.extend_from_slice(&IDENTITY_COL_MAJOR);
                        (next, "identity")
                    }
                };
                self.prev.clone_from(&v);
                Ok((v, source))
            }
            Some(Layout::Pairwise) => {
                let source = if file.is_some() {
                    "shipped"
                } else {
                    "identity"
                };
                let m = file
                    .as_deref()
                    .map(row_to_col_major)
                    .unwrap_or(IDENTITY_COL_MAJOR);
                self.window.pop_front();
                self.window.push_back(m);
                Ok((self.window.iter().flatten().copied().collect(), source))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pairwise_files_are_restacked_column_major_with_offset_two() {
        let dir = tempfile::tempdir().unwrap();
        for k in 0..5u32 {
            let p = dir.path().join(format!("h{k}.txt"));
            // row-major text: H = [[1, k, 2], [3, 1, 4], [0, 0, 1]]
            std::fs::write(&p, format!("1 {k} 2\r\n3 1 4\r\n0 0 1")).unwrap();
        }
        let files = NumberedFiles::list(dir.path(), "h", ".txt")
            .unwrap()
            .unwrap();
        let s = read_stacks(&files, 6).unwrap();
        assert_eq!(s.layout, Some(Layout::Pairwise));
        assert_eq!(s.values[0], identity_stack());
        // frame 4 ends with h2; column-major: H11 H21 H31 H12 ...
        let last = &s.values[3][126..135];
        assert_eq!(last, &[1.0, 3.0, 0.0, 2.0, 1.0, 0.0, 2.0, 4.0, 1.0]);
        // the block before is h1
        assert_eq!(s.values[3][117 + 3], 1.0);
        assert_eq!(&s.values[3][..9], &IDENTITY_COL_MAJOR);
        assert!(s.missing.is_empty());
    }

    #[test]
    fn stacked_files_and_a_missing_tail() {
        let dir = tempfile::tempdir().unwrap();
        for k in 0..2u32 {
            let p = dir.path().join(format!("h{k}.txt"));
            let v: Vec<String> = (0..135)
                .map(|i| format!("{}", if i % 9 == 0 { 1.0 } else { k as f64 + 0.5 }))
                .collect();
            std::fs::write(&p, v.join(" ")).unwrap();
        }
        let files = NumberedFiles::new(dir.path(), "h", ".txt", vec![0, 1]);
        let s = read_stacks(&files, 4).unwrap();
        assert_eq!(s.layout, Some(Layout::Stacked));
        assert_eq!(s.values[2][1], 1.5);
        assert_eq!(s.missing, vec![4]);
        assert_eq!(&s.values[3][126..], &IDENTITY_COL_MAJOR);
    }

    #[test]
    fn wrong_counts_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("h0.txt");
        std::fs::write(&p, "1 2 3").unwrap();
        let files = NumberedFiles::new(dir.path(), "h", ".txt", vec![0]);
        assert!(p.is_file());
        assert!(read_stacks(&files, 3)
            .unwrap_err()
            .to_string()
            .contains("h0.txt"));
    }
}
