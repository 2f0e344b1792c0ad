//! A raw Panoptic recording's bodies (`hdPose3d/body3DScene_{K}.json`, one file per skeleton
//! frame) read in two passes, so that a long recording is never held.
//!
//! The first pass ([`HdPoseTracks::read`]) checks and hashes every file and keeps, per body
//! id, each sample's time, its file and the trunk's integrated rotation (what the alignment
//! matches against the camera): 36 bytes a sample. After the alignment, a [`BodyStream`]
//! answers a body's pose at any time as `raw::Stream` would on the whole recording,
//! reading the two files around the time; the last few files parsed are kept, so that the
//! wearer's and the interactee's queries at one video frame share them.

use crate::clock::{interpolate_fetched, max_gap_of};
use crate::error::feature_err;
use crate::error::{IngestError, Result};
use sha2::{Digest, Sha256};
use std::cell::RefCell;
use std::collections::{BTreeMap, VecDeque};
use std::path::Path;
use std::rc::Rc;
use you2me_features::{PanopticFiles, PanopticFrame, TrunkIntegrator};

/// Parsed files kept for the queries: the two around a time, for the wearer and the
/// interactee, with room for the next.
const RECENT_FILES: usize = 4;

/// One body id's samples, from the first pass.
#[derive(Debug, Default)]
pub(crate) struct Track {
    /// Seconds since the first file's `univTime`.
    pub times: Vec<f64>,
    /// The integrated trunk rotation at each sample (yaw, pitch, roll).
    pub trunk: Vec<[f64; 3]>,
    files: Vec<u32>,
    integrator: TrunkIntegrator,
}

/// Every body id's [`Track`], and the hash of every file's content.
pub(crate) struct HdPoseTracks {
    pub by_id: BTreeMap<i64, Track>,
    /// SHA-256 over every frame's index, time and bodies, in file order.
    pub hash: String,
    files: Rc<SceneFiles>,
}

impl HdPoseTracks {
    pub(crate) fn read(dir: &Path) -> Result<HdPoseTracks> {
        let files = PanopticFiles::list(dir).map_err(|e| feature_err(dir, e))?;
        if files.len() > u32::MAX as usize {
            return Err(IngestError::parse(
                dir,
                format!("{} files: more than this reader indexes", files.len()),
            ));
        }
        let mut by_id: BTreeMap<i64, Track> = BTreeMap::new();
        let mut h = Sha256::new();
        let mut t0 = None;
        files
            .walk(|i, f| {
                h.update(format!("{}|{}|", f.index, f.univ_time_ms).as_bytes());
                let t0 = *t0.get_or_insert(f.univ_time_ms);
                for b in &f.bodies {
                    h.update(b.id.to_le_bytes());
                    for j in &b.joints {
                        for v in j {
                            h.update(v.to_le_bytes());
                        }
                    }
                    let track = by_id.entry(b.id).or_default();
                    track.times.push((f.univ_time_ms - t0) / 1000.0);
                    track.files.push(i as u32);
                    let rotation = track
                        .integrator
                        .push(you2me_features::panoptic_trunk_frame(b));
                    track.trunk.push(rotation);
                }
                Ok(())
            })
            .map_err(|e| feature_err(dir, e))?;
        if by_id.is_empty() {
            return Err(IngestError::parse(dir, "no body in any frame"));
        }
        let hash = you2me_core::manifest::hex(&h.finalize());
        Ok(HdPoseTracks {
            by_id,
            hash,
            files: Rc::new(SceneFiles {
                files,
                recent: RefCell::new(VecDeque::new()),
            }),
        })
    }

    /// The stream of body `id` (its track handed over; `None` for an unknown id).
    pub(crate) fn stream(&mut self, id: i64) -> Option<BodyStream> {
        let track = self.by_id.remove(&id)?;
        Some(BodyStream {
            id,
            max_gap: max_gap_of(&track.times),
            times: track.times,
            files: track.files,
            scenes: self.files.clone(),
        })
    }
}

/// The folder's files and the last few parsed.
struct SceneFiles {
    files: PanopticFiles,
    recent: RefCell<VecDeque<(u32, Rc<PanopticFrame>)>>,
}

impl SceneFiles {
    /// Body `id`'s row (x, y, z, confidence per joint) in file `file`.
    fn body_row(&self, file: u32, id: i64) -> Result<Vec<f64>> {
        let cached = self
            .recent
            .borrow()
            .iter()
            .find(|(f, _)| *f == file)
            .map(|(_, s)| s.clone());
        let scene = match cached {
            Some(s) => s,
            None => {
                let path = self.files.path(file as usize);
                let s = Rc::new(
                    self.files
                        .read(file as usize)
                        .map_err(|e| feature_err(&path, e))?,
                );
                let mut recent = self.recent.borrow_mut();
                if recent.len() == RECENT_FILES {
                    recent.pop_front();
                }
                recent.push_back((file, s.clone()));
                s
            }
        };
        let body = scene.bodies.iter().find(|b| b.id == id).ok_or_else(|| {
            IngestError::parse(
                self.files.path(file as usize),
                format!("body {id} is gone: the file changed while it was read"),
            )
        })?;
        Ok(body.joints.iter().flatten().copied().collect())
    }
}

/// One body's poses at any time, as `raw::Stream::at` gives them on the whole
/// recording (see the module doc).
pub(crate) struct BodyStream {
    id: i64,
    times: Vec<f64>,
    files: Vec<u32>,
    max_gap: f64,
    scenes: Rc<SceneFiles>,
}

impl BodyStream {
    /// Linear interpolation at `q`; `None` outside the stream or across a gap. Columns listed
    /// in `min_cols` take the smaller neighbour instead (confidences: -1 marks invalid).
    pub(crate) fn at(&self, q: f64, min_cols: &[usize]) -> Result<Option<Vec<f64>>> {
        interpolate_fetched(&self.times, self.max_gap, q, min_cols, |i| {
            self.scenes.body_row(self.files[i], self.id)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::Stream;

    fn scene(t: f64, bodies: &[(i64, f64)]) -> String {
        let b: Vec<String> = bodies
            .iter()
            .map(|(id, x)| {
                let j: Vec<String> = (0..19)
                    .flat_map(|k| {
                        [
                            format!("{}", x + k as f64),
                            format!("{}", -x),
                            "1".into(),
                            "0.5".into(),
                        ]
                    })
                    .collect();
                format!("{{\"id\": {id}, \"joints19\": [{}]}}", j.join(","))
            })
            .collect();
        format!("{{\"univTime\": {t}, \"bodies\": [{}]}}", b.join(","))
    }

    /// The streams answer every query (on samples, between them, across a gap, outside) as a
    /// stream holding every sample does.
    #[test]
    fn streams_read_as_queried_answer_as_the_held_samples() {
        let dir = tempfile::tempdir().unwrap();
        let mut held: BTreeMap<i64, (Vec<f64>, Vec<Vec<f64>>)> = BTreeMap::new();
        for k in 0..60u64 {
            // 30 Hz, a dropout of body 2 at 20..30, body 3 only in the second half
            let t = 1000.0 + k as f64 * 33.3;
            let mut bodies = vec![(1, k as f64 * 0.1)];
            if !(20..30).contains(&k) {
                bodies.push((2, 5.0 + k as f64 * 0.2));
            }
            if k >= 30 {
                bodies.push((3, -1.0));
            }
            std::fs::write(
                dir.path().join(format!("body3DScene_{k:08}.json")),
                scene(t, &bodies),
            )
            .unwrap();
            let frame = you2me_features::PanopticFiles::list(dir.path()).unwrap();
            let f = frame.read(frame.len() - 1).unwrap();
            for b in &f.bodies {
                let e = held.entry(b.id).or_default();
                e.0.push((t - 1000.0) / 1000.0);
                e.1.push(b.joints.iter().flatten().copied().collect());
            }
        }
        let mut tracks = HdPoseTracks::read(dir.path()).unwrap();
        assert_eq!(
            tracks.by_id.keys().copied().collect::<Vec<_>>(),
            vec![1, 2, 3]
        );
        assert_eq!(tracks.by_id[&2].times.len(), 50);
        let conf: Vec<usize> = (0..19).map(|j| 4 * j + 3).collect();
        for id in [1, 2, 3] {
            let (t, rows) = held.remove(&id).unwrap();
            let whole = Stream::new(t.clone(), rows);
            let stream = tracks.stream(id).unwrap();
            let mut queries: Vec<f64> = (0..200).map(|i| -0.1 + i as f64 * 0.0111).collect();
            queries.extend(t.iter().copied());
            queries.push(0.95); // earlier than the last query: files are read again
            for q in queries {
                assert_eq!(
                    stream.at(q, &conf).unwrap(),
                    whole.at(q, &conf),
                    "body {id} at {q}"
                );
            }
        }
        assert!(tracks.stream(1).is_none(), "a track is handed over once");
    }

    #[test]
    fn a_file_that_changes_between_the_passes_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        for k in 0..5u64 {
            std::fs::write(
                dir.path().join(format!("body3DScene_{k}.json")),
                scene(k as f64 * 33.3, &[(1, 0.0), (2, 1.0)]),
            )
            .unwrap();
        }
        let mut tracks = HdPoseTracks::read(dir.path()).unwrap();
        std::fs::write(
            dir.path().join("body3DScene_3.json"),
            scene(99.9, &[(1, 0.0)]),
        )
        .unwrap();
        let s = tracks.stream(2).unwrap();
        let e = s.at(0.0999, &[]).unwrap_err().to_string();
        assert!(
            e.contains("body3DScene_3.json") && e.contains("body 2 is gone"),
            "{e}"
        );
    }
}
