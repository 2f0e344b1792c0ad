//! OpenPose files and the skeletons resampled at the video's frame times.

use super::*;

/// The OpenPose files of a recording by 0-based video frame, read in two passes: [`Self::read`]
/// hashes every file in the frame range and takes the coordinate scale from all of them; the
/// writing pass reads each frame's file again ([`Self::detection`]), so the detections are
/// never all in memory.
pub(crate) struct OpenPoseFiles {
    dir: PathBuf,
    /// (video frame, file name), sorted by frame, within the range read.
    files: Vec<(u32, String)>,
    /// `unit` or `pixels` ([`openpose::scale_of`]).
    pub(crate) scale: &'static str,
}

impl OpenPoseFiles {
    /// `None` when `dir` does not exist. Two files for one frame are an error naming the second.
    pub(crate) fn read(
        dir: &Path,
        range: std::ops::RangeInclusive<u32>,
        hasher: &mut Sha256,
    ) -> Result<Option<OpenPoseFiles>> {
        if !dir.is_dir() {
            return Ok(None);
        }
        let mut files: BTreeMap<u32, String> = BTreeMap::new();
        for p in list_dir(dir)? {
            let Some(name) = p.file_name().map(|n| n.to_string_lossy().to_string()) else {
                continue;
            };
            let Some(stem) = name.strip_suffix("_keypoints.json") else {
                continue;
            };
            let frame = if let Some(n) = text::frame_number(&name, "imxx", "_keypoints.json") {
                n.checked_sub(1)
            } else {
                stem.rsplit('_')
                    .next()
                    .filter(|d| {
                        !d.is_empty() && d.len() <= 12 && d.bytes().all(|b| b.is_ascii_digit())
                    })
                    .and_then(|d| d.parse::<u32>().ok())
            };
            let Some(frame) = frame else { continue };
            if files.insert(frame, name).is_some() {
                return Err(IngestError::parse(
                    &p,
                    format!("a second OpenPose file for video frame {frame}"),
                ));
            }
        }
        let files: Vec<(u32, String)> = files
            .into_iter()
            .filter(|(f, _)| range.contains(f))
            .collect();
        let (mut max, mut any) = (0.0f64, false);
        for (_, name) in &files {
            let path = dir.join(name);
            let bytes = text::read_limited(&path, text::MAX_JSON_BYTES)?;
            hasher.update(name.as_bytes());
            hasher.update(&bytes);
            let (m, a) = openpose::scale_evidence(&openpose::read(&path)?);
            max = max.max(m);
            any |= a;
        }
        Ok(Some(OpenPoseFiles {
            dir: dir.to_path_buf(),
            files,
            scale: openpose::scale_of(max, any),
        }))
    }

    /// Files in the range read.
    pub(crate) fn len(&self) -> usize {
        self.files.len()
    }

    /// The detection of video frame `frame`, read again; `None` without a file.
    pub(crate) fn detection(&self, frame: u32) -> Result<Option<openpose::Detection>> {
        match self.files.binary_search_by_key(&frame, |(f, _)| *f) {
            Ok(i) => Ok(Some(openpose::read(&self.dir.join(&self.files[i].1))?)),
            Err(_) => Ok(None),
        }
    }
}

/// The wearer's and interactee's skeleton streams with the alignment: each video frame's
/// released-convention poses (with confidences and body ids for Panoptic) are interpolated
/// when the frame is written, so memory holds no resampled copy of the sequence (and, for
/// Kinect CSV files, not the stream either: [`CsvStream`]).
pub(crate) struct Resampled {
    pub(crate) sync: OffsetOverride,
    pub(crate) fps: f64,
    pub(crate) wearer: Source,
    pub(crate) interactee: Option<Source>,
    pub(crate) ids: Option<(i64, Option<i64>)>,
}

/// Where a person's samples come from: a Panoptic body's files or a Kinect CSV, each read as
/// it is queried.
pub(crate) enum Source {
    Panoptic(crate::hdpose::BodyStream),
    KinectCsv(CsvStream),
}

/// The confidence column of each joint in a Panoptic row (x, y, z, confidence per joint).
pub(crate) const PANOPTIC_CONF_COLS: [usize; 19] = {
    let mut c = [0; 19];
    let mut j = 0;
    while j < 19 {
        c[j] = 4 * j + 3;
        j += 1;
    }
    c
};

/// One stream's sample at a video frame: the pose and, for Panoptic, the confidences.
pub(crate) type Person = (Pose, Option<Vec<f64>>);

impl Resampled {
    pub(crate) fn panoptic(&self) -> bool {
        matches!(self.wearer, Source::Panoptic(_))
    }

    fn person(&self, source: &Source, v: usize) -> Result<Option<Person>> {
        let t = skeleton_time(&self.sync, v, self.fps);
        Ok(match source {
            Source::Panoptic(stream) => stream.at(t, &PANOPTIC_CONF_COLS)?.map(|r| {
                (
                    rows_to_pose(&r, 4),
                    Some(r.chunks_exact(4).map(|c| c[3]).collect()),
                )
            }),
            Source::KinectCsv(csv) => csv
                .at(t)?
                .map(|r| (kinect_release_normalise(&rows_to_pose(&r, 3)), None)),
        })
    }

    /// The wearer at video frame `v` (0-based); `None` outside the stream or in a gap.
    pub(crate) fn wearer(&self, v: usize) -> Result<Option<Person>> {
        self.person(&self.wearer, v)
    }

    /// The interactee at video frame `v`: `None` without an interactee stream, NaN (and
    /// confidence -1) where the stream has no sample.
    pub(crate) fn interactee(&self, v: usize) -> Result<Option<Person>> {
        let Some(s) = self.interactee.as_ref() else {
            return Ok(None);
        };
        let panoptic = self.panoptic();
        let j = if panoptic { 19 } else { 25 };
        Ok(Some(self.person(s, v)?.unwrap_or_else(|| {
            (vec![[f64::NAN; 3]; j], panoptic.then(|| vec![-1.0; j]))
        })))
    }

    /// Video frames of `0..n` outside the interactee's stream (one forward pass).
    pub(crate) fn interactee_missing(&self, n: usize) -> Result<usize> {
        let Some(s) = self.interactee.as_ref() else {
            return Ok(0);
        };
        let mut missing = 0;
        for v in 0..n {
            if self.person(s, v)?.is_none() {
                missing += 1;
            }
        }
        Ok(missing)
    }

    /// The first and last video frame of `0..n` with a wearer sample, and how many have one
    /// (one forward pass).
    pub(crate) fn wearer_coverage(&self, n: usize) -> Result<Option<(usize, usize, usize)>> {
        let mut out: Option<(usize, usize, usize)> = None;
        for v in 0..n {
            if self.wearer(v)?.is_some() {
                out = Some(match out {
                    None => (v, v, 1),
                    Some((first, _, count)) => (first, v, count + 1),
                });
            }
        }
        Ok(out)
    }
}

pub(crate) fn skeleton_time(sync: &OffsetOverride, frame: usize, fps: f64) -> f64 {
    sync.offset_s + sync.rate * frame as f64 / fps
}

pub(crate) fn rows_to_pose(row: &[f64], stride: usize) -> Pose {
    row.chunks_exact(stride)
        .map(|c| [c[0], c[1], c[2]])
        .collect()
}

pub(crate) fn sync_info(est: &SyncEstimate) -> OffsetOverride {
    OffsetOverride {
        offset_s: est.offset_s,
        rate: est.rate,
    }
}
