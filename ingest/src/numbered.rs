//! The numbered files of one release folder (`imxx{N}.jpg`, `h{N}.txt`, ...), listed once and
//! kept as the folder, the name pattern and the sorted frame numbers.
//!
//! A release sequence has up to five such folders of tens of thousands of files each. Kept as
//! a map from number to full path, the listing alone cost about 0.4 KB per frame of ingest
//! memory; numbers only cost 4 bytes, and the path is rebuilt when a file is read. That is
//! exact because [`crate::text::frame_number`] accepts only the canonical spelling (no
//! leading zeros), so `prefix{N}suffix` is the one name of frame N.

use crate::error::{IngestError, Result};
use crate::text;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NumberedFiles {
    dir: PathBuf,
    prefix: String,
    suffix: String,
    /// Sorted, distinct.
    numbers: Vec<u32>,
}

impl NumberedFiles {
    /// Files `dir/prefix{N}suffix` for the given numbers (sorted and deduplicated here).
    pub fn new(dir: &Path, prefix: &str, suffix: &str, mut numbers: Vec<u32>) -> NumberedFiles {
        numbers.sort_unstable();
        numbers.dedup();
        NumberedFiles {
            dir: dir.to_path_buf(),
            prefix: prefix.to_string(),
            suffix: suffix.to_string(),
            numbers,
        }
    }

    /// List the files of `dir` named `prefix{N}suffix`; `None` when the folder does not exist.
    pub fn list(dir: &Path, prefix: &str, suffix: &str) -> Result<Option<NumberedFiles>> {
        let meta = match std::fs::metadata(dir) {
            Ok(m) => m,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(IngestError::io(dir, e)),
        };
        if !meta.is_dir() {
            return Err(IngestError::parse(dir, "expected a folder"));
        }
        let mut numbers = Vec::new();
        for entry in std::fs::read_dir(dir).map_err(|e| IngestError::io(dir, e))? {
            let entry = entry.map_err(|e| IngestError::io(dir, e))?;
            let name = entry.file_name();
            let Some(name) = name.to_str() else { continue };
            if let Some(n) = text::frame_number(name, prefix, suffix) {
                numbers.push(n);
            }
        }
        Ok(Some(NumberedFiles::new(dir, prefix, suffix, numbers)))
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The path of number `n`, whether or not it was listed.
    pub fn path(&self, n: u32) -> PathBuf {
        self.dir.join(format!("{}{n}{}", self.prefix, self.suffix))
    }

    pub fn contains(&self, n: u32) -> bool {
        self.numbers.binary_search(&n).is_ok()
    }

    /// The path of number `n` when it was listed.
    pub fn get(&self, n: u32) -> Option<PathBuf> {
        self.contains(n).then(|| self.path(n))
    }

    pub fn len(&self) -> usize {
        self.numbers.len()
    }

    pub fn is_empty(&self) -> bool {
        self.numbers.is_empty()
    }

    /// The highest number listed.
    pub fn last(&self) -> Option<u32> {
        self.numbers.last().copied()
    }

    /// The numbers, ascending.
    pub fn numbers(&self) -> &[u32] {
        &self.numbers
    }

    /// (number, path) in ascending order.
    pub fn iter(&self) -> impl Iterator<Item = (u32, PathBuf)> + '_ {
        self.numbers.iter().map(|&n| (n, self.path(n)))
    }

    /// Check that the files are exactly 1..=n and return n, naming the first missing file.
    pub fn contiguous_from_one(&self) -> Result<u32> {
        let n = self.last().unwrap_or(0);
        // sorted and distinct, so 1..=n are all there exactly when the k-th number above 0 is k
        // (a file numbered 0 is not a frame and is ignored)
        let first_missing = self
            .numbers
            .iter()
            .filter(|&&x| x != 0)
            .zip(1u32..)
            .find(|(&got, want)| got != *want)
            .map(|(_, want)| want);
        if let Some(missing) = first_missing {
            return Err(IngestError::parse(
                self.path(missing),
                format!("frame gap: frame {missing} is missing but frame {n} exists"),
            ));
        }
        Ok(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn listing_keeps_canonical_names_only_and_rebuilds_paths() {
        let dir = tempfile::tempdir().unwrap();
        for name in [
            "imxx1.jpg",
            "imxx3.jpg",
            "imxx2.jpg",
            "imxx02.jpg",
            "imxx4.png",
            "other.jpg",
        ] {
            std::fs::write(dir.path().join(name), b"x").unwrap();
        }
        let f = NumberedFiles::list(dir.path(), "imxx", ".jpg")
            .unwrap()
            .unwrap();
        assert_eq!(f.numbers(), &[1, 2, 3]);
        assert_eq!(f.get(2), Some(dir.path().join("imxx2.jpg")));
        assert_eq!(f.get(4), None);
        assert!(f.get(2).unwrap().is_file());
        assert_eq!(f.contiguous_from_one().unwrap(), 3);
        assert!(
            NumberedFiles::list(&dir.path().join("nope"), "imxx", ".jpg")
                .unwrap()
                .is_none()
        );
    }

    #[test]
    fn a_gap_names_the_first_missing_file() {
        let f = NumberedFiles::new(Path::new("/d"), "p", ".txt", vec![5, 1, 2, 4]);
        let e = f.contiguous_from_one().unwrap_err().to_string();
        assert!(
            e.contains("p3.txt") && e.contains("frame 3 is missing but frame 5 exists"),
            "{e}"
        );
        let e = NumberedFiles::new(Path::new("/d"), "p", ".txt", vec![2, 3])
            .contiguous_from_one()
            .unwrap_err()
            .to_string();
        assert!(e.contains("p1.txt"), "{e}");
        assert_eq!(
            NumberedFiles::new(Path::new("/d"), "p", ".txt", vec![])
                .contiguous_from_one()
                .unwrap(),
            0
        );
    }
}
