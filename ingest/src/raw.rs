//! Raw, unsynchronised recordings: the ego video plus a skeleton stream on its own clock,
//! aligned and written in the same MCAP layout as a release sequence.
//!
//! Layout (`<root>/{kinect,cmu}/<seq>/unprocessed/`, as the release and `synth --unprocessed`
//! have it):
//! * exactly one video (`.mp4`, `.mov`, `.mkv`, `.avi`; e.g. the GoPro file);
//! * Kinect: `kinect_skeleton.csv` (wearer) and optionally `kinect_skeleton_interactee.csv`,
//!   camera-space metres with a timestamp column (see `you2me_features::raw`);
//! * Panoptic: `hdPose3d/body3DScene_{K}.json` with `univTime`;
//! * optionally `openpose/`: OpenPose run on the video, `<name>_{F:012}_keypoints.json`
//!   (F = 0-based video frame, OpenPose's naming for video input) or `imxx{N}_keypoints.json`.
//!
//! The clocks are aligned by [`you2me_features::estimate_offset`] (camera rotation rates from
//! the homographies against the wearer's trunk rotation rates: yaw, pitch and roll), unless `--offset` gives the alignment.
//! For Panoptic the wearer is the body whose trunk turns with the camera. Skeletons are
//! resampled at the video frames by linear interpolation; the sequence covers the video
//! frames inside the skeleton stream. Two passes over the video: one for the homographies
//! (needed before anything can be aligned), one streaming frames into the MCAP, so memory does
//! not grow with the video's length beyond the per-frame features.

use crate::error::{IngestError, Result};
use crate::release::SequenceDir;
use crate::{jpeg, openpose, text};
use opencv::prelude::*;
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use you2me_core::format::{
    FrameRecord, HomographyMsg, SequenceMeta, SequenceWriter, SyncInfo, WearerChoice,
};
use you2me_core::manifest::{hex, ManifestEntry};
use you2me_core::skeleton::{kinect_release_normalise, Pose};
use you2me_core::{Activity, Capture};
use you2me_features::{FeatureError, HomographyOptions, SyncEstimate, VideoReader};

/// Video file extensions recognised in `unprocessed/`.
pub const VIDEO_EXTENSIONS: [&str; 4] = ["mp4", "mov", "mkv", "avi"];
/// Largest skeleton CSV read (a 100k-sample Kinect stream is about 80 MB).
pub const MAX_SKELETON_CSV_BYTES: u64 = 2 << 30;
/// A Panoptic wearer must out-correlate every other body by this much.
pub const MIN_WEARER_MARGIN: f64 = 0.1;
/// Focal length of the 100x100 feature image for a GoPro-like 110 deg field of view. The
/// correlation is normalised, so a wrong value only weighs yaw and pitch (pixels / focal
/// length) against roll (an angle in the image).
const NOMINAL_F100: f64 = 35.0;

/// An alignment given by the user: `skeleton_s = offset_s + rate * video_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OffsetOverride {
    pub offset_s: f64,
    pub rate: f64,
}

/// Options of one raw sequence's ingest.
#[derive(Debug, Clone, Default)]
pub struct RawOptions {
    /// Panoptic body id of the wearer (skips the wearer search, not the alignment).
    pub wearer_override: Option<i64>,
    /// Re-encode the video frames as JPEG into the MCAP.
    pub images: bool,
    /// Skip the estimate and use this alignment.
    pub offset: Option<OffsetOverride>,
    /// The s_t extractor (imported rows are indexed by video frame).
    pub scene: crate::scene::Scene,
}

/// Find `<root>/{kinect,cmu}/<seq>/unprocessed` (also one level further down). Sorted.
pub fn discover(root: &Path) -> Result<Vec<SequenceDir>> {
    Ok(crate::discover_with(root, "unprocessed")?.sequences)
}

fn list_dir(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).map_err(|e| IngestError::io(dir, e))? {
        out.push(e.map_err(|e| IngestError::io(dir, e))?.path());
    }
    out.sort();
    Ok(out)
}

/// The one video file of `unprocessed/`.
pub fn find_video(raw_dir: &Path) -> Result<PathBuf> {
    let videos: Vec<PathBuf> = list_dir(raw_dir)?
        .into_iter()
        .filter(|p| p.is_file())
        .filter(|p| {
            let name = p
                .file_name()
                .map(|n| n.to_string_lossy().to_string())
                .unwrap_or_default();
            !name.starts_with('.')
                && p.extension()
                    .map(|e| e.to_string_lossy().to_ascii_lowercase())
                    .is_some_and(|e| VIDEO_EXTENSIONS.contains(&e.as_str()))
        })
        .collect();
    match videos.as_slice() {
        [one] => Ok(one.clone()),
        [] => Err(IngestError::parse(
            raw_dir,
            format!(
                "no video file ({}) in the raw folder",
                VIDEO_EXTENSIONS.join(", ")
            ),
        )),
        many => Err(IngestError::parse(
            raw_dir,
            format!(
                "{} video files; keep exactly one ego video here: {}",
                many.len(),
                many.iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        )),
    }
}

/// Hash of the raw inputs' names, sizes and mtimes plus the options (to skip unchanged
/// sequences on a rerun).
pub fn input_hash(seq: &SequenceDir, opts: &RawOptions) -> Result<String> {
    let mut h = Sha256::new();
    h.update(
        format!(
            "raw|{:?}|{}|{:?}|{}|{:?}|{}",
            seq.capture,
            seq.name,
            opts.wearer_override,
            opts.images,
            opts.offset,
            opts.scene.fingerprint(&seq.name)
        )
        .as_bytes(),
    );
    h.update(you2me_core::TOOL_VERSION.as_bytes());
    let raw = seq.dir.join("unprocessed");
    let mut stack = vec![raw.clone()];
    while let Some(d) = stack.pop() {
        for p in list_dir(&d)? {
            let md = std::fs::metadata(&p).map_err(|e| IngestError::io(&p, e))?;
            if md.is_dir() {
                stack.push(p);
                continue;
            }
            let mtime = md
                .modified()
                .ok()
                .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok());
            let rel = p.strip_prefix(&raw).unwrap_or(&p).display().to_string();
            h.update(format!("{rel}|{}|{mtime:?}\n", md.len()).as_bytes());
        }
    }
    Ok(hex(&h.finalize()))
}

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
struct CsvCursor {
    reader: Option<you2me_features::KinectCsv>,
    /// The latest sample before the last query, and the first at or after it.
    before: Option<(f64, Vec<f64>)>,
    after: Option<(f64, Vec<f64>)>,
    last_query: f64,
}

fn kinect_row(s: &you2me_features::KinectSample) -> Vec<f64> {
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
fn camera_rotation_rates(video: &Path, pairs: &[[f64; 9]], frames: usize) -> Result<Vec<[f64; 3]>> {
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
struct Resampled {
    sync: OffsetOverride,
    fps: f64,
    wearer: Source,
    interactee: Option<Source>,
    ids: Option<(i64, Option<i64>)>,
}

/// Where a person's samples come from: a Panoptic body's files or a Kinect CSV, each read as
/// it is queried.
enum Source {
    Panoptic(crate::hdpose::BodyStream),
    KinectCsv(CsvStream),
}

/// The confidence column of each joint in a Panoptic row (x, y, z, confidence per joint).
const PANOPTIC_CONF_COLS: [usize; 19] = {
    let mut c = [0; 19];
    let mut j = 0;
    while j < 19 {
        c[j] = 4 * j + 3;
        j += 1;
    }
    c
};

/// One stream's sample at a video frame: the pose and, for Panoptic, the confidences.
type Person = (Pose, Option<Vec<f64>>);

impl Resampled {
    fn panoptic(&self) -> bool {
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
    fn wearer(&self, v: usize) -> Result<Option<Person>> {
        self.person(&self.wearer, v)
    }

    /// The interactee at video frame `v`: `None` without an interactee stream, NaN (and
    /// confidence -1) where the stream has no sample.
    fn interactee(&self, v: usize) -> Result<Option<Person>> {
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
    fn interactee_missing(&self, n: usize) -> Result<usize> {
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
    fn wearer_coverage(&self, n: usize) -> Result<Option<(usize, usize, usize)>> {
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

fn skeleton_time(sync: &OffsetOverride, frame: usize, fps: f64) -> f64 {
    sync.offset_s + sync.rate * frame as f64 / fps
}

fn rows_to_pose(row: &[f64], stride: usize) -> Pose {
    row.chunks_exact(stride)
        .map(|c| [c[0], c[1], c[2]])
        .collect()
}

fn sync_info(est: &SyncEstimate) -> OffsetOverride {
    OffsetOverride {
        offset_s: est.offset_s,
        rate: est.rate,
    }
}

/// Read one raw sequence, align it and write `out_file` (atomically).
pub fn ingest_raw_sequence(
    seq: &SequenceDir,
    out_file: &Path,
    opts: &RawOptions,
) -> Result<ManifestEntry> {
    let name = seq.name.as_str();
    let activity = Activity::from_sequence_name(name).ok_or_else(|| {
        IngestError::seq(
            name,
            "no activity token (convo, patty/hand, catch, sport/sports) in the name",
        )
    })?;
    let raw_dir = seq.dir.join("unprocessed");
    let video = find_video(&raw_dir)?;
    let mut warnings = Vec::new();
    let mut hashes: BTreeMap<String, String> = BTreeMap::new();

    // Pass 1: homographies (and the frame count) from the video, kept as the pairwise
    // matrices (9 numbers per frame); each frame's 135-number stack is built when written.
    let (pairs, n_video) = you2me_features::pairs_from_video(&video, &HomographyOptions::default())
        .map_err(|e| feature_err(&video, e))?;
    // opened now for its frame rate, read in pass 2
    let mut reader = VideoReader::open(&video).map_err(|e| feature_err(&video, e))?;
    let fps = if reader.fps > 0.0 {
        reader.fps
    } else {
        warnings.push("the video declares no frame rate: 30 fps assumed".into());
        30.0
    };
    let camera_rates = camera_rotation_rates(&video, &pairs, n_video)?;
    hashes.insert("video".into(), crate::file_sha256(&video)?);

    let timing = VideoTiming {
        fps,
        frames: n_video,
        rotation_rates: &camera_rates,
    };
    let mut record = Record {
        hashes: &mut hashes,
        warnings: &mut warnings,
    };
    let (sync, estimate, resampled) = match seq.capture {
        Capture::Kinect => kinect(seq, &raw_dir, &timing, opts, &mut record)?,
        Capture::Panoptic => panoptic(seq, &raw_dir, &timing, opts, &mut record)?,
    };

    // The sequence: video frames whose wearer sample exists, from the first to the last.
    let Some((first, last, covered)) = resampled.wearer_coverage(n_video)? else {
        return Err(IngestError::seq(
            name,
            format!(
                "the skeleton stream does not overlap the video at offset {:.4} s, rate {:.6} (video {n_video} frames at {fps} fps)",
                sync.offset_s, sync.rate
            ),
        ));
    };
    let n = last - first + 1;
    if first > 0 || last + 1 < n_video {
        warnings.push(format!(
            "video frames {}..{} of {n_video} lie outside the skeleton stream and are dropped",
            first, last
        ));
    }
    let gaps = last - first + 1 - covered;
    if gaps > 0 {
        warnings.push(format!(
            "{gaps} frame(s) fall into gaps of the skeleton stream (scored as invalid)"
        ));
    }

    let mut op_hasher = Sha256::new();
    let detections = OpenPoseFiles::read(
        &raw_dir.join("openpose"),
        first as u32..=last as u32,
        &mut op_hasher,
    )?;
    match &detections {
        None => {
            warnings.push("no unprocessed/openpose folder: the interactee is never detected".into())
        }
        Some(d) => {
            hashes.insert("openpose".into(), hex(&op_hasher.finalize()));
            let missing = n - d.len();
            if missing > 0 {
                warnings.push(format!(
                    "{missing} frame(s) without an OpenPose file (no detection)"
                ));
            }
        }
    }
    let op_scale = detections
        .as_ref()
        .map_or(openpose::scale_of(0.0, false), |d| d.scale);

    // Pass 2: stream the frames into the MCAP.
    let seq_scene = opts.scene.for_sequence(name, n_video)?;
    let mut writer = SequenceWriter::create(out_file, seq.capture, fps)?;
    let joints = seq.capture.joint_set().len();
    let nan_pose = vec![[f64::NAN; 3]; joints];
    let mut size = (0u32, 0u32);
    // frames without a wearer or whose wearer's shoulders give no person-centric frame
    let mut undefined = 0;
    for v in 0..=last {
        let frame_err = |m: String| IngestError::parse(&video, format!("frame {}: {m}", v + 1));
        let Some(bgr) = reader.next_frame().map_err(|e| feature_err(&video, e))? else {
            return Err(frame_err(format!(
                "the second decode ended early ({} frames in the first)",
                n_video
            )));
        };
        if v < first {
            continue;
        }
        let k = (v - first + 1) as u32;
        let (w, h) = (bgr.cols() as u32, bgr.rows() as u32);
        if k == 1 {
            size = (w, h);
        } else if size != (w, h) {
            return Err(frame_err(format!(
                "frame is {w}x{h}, earlier frames are {}x{}",
                size.0, size.1
            )));
        }
        let scene = seq_scene.of_frame(v, None, Some(&bgr))?;
        let jpeg_bytes = if opts.images {
            Some(jpeg::encode_bgr(&bgr).map_err(frame_err)?)
        } else {
            None
        };
        let det = match &detections {
            Some(d) => d.detection(v as u32)?,
            None => None,
        };
        let keypoints = openpose::keypoints_msg(det.as_ref(), op_scale, k, w, h);
        let hmsg = HomographyMsg {
            frame: k,
            source: "recomputed".into(),
            values: you2me_features::stack_from_pairs(&pairs, v + 1),
        };
        let wearer_sample = resampled.wearer(v)?;
        if wearer_sample
            .as_ref()
            .is_none_or(|(p, _)| you2me_core::frame::BodyFrame::of_pose(seq.capture, p).is_err())
        {
            undefined += 1;
        }
        // Panoptic frames without the wearer carry confidence -1 (invalid) for every joint
        let no_conf = vec![-1.0; joints];
        let wearer_conf = match &wearer_sample {
            Some((_, c)) => c.as_deref(),
            None => resampled.panoptic().then_some(no_conf.as_slice()),
        };
        let interactee = resampled.interactee(v)?;
        let rec = FrameRecord {
            frame: k,
            wearer_released: wearer_sample.as_ref().map_or(&nan_pose, |(p, _)| p),
            wearer_confidence: wearer_conf,
            wearer_body_id: resampled
                .ids
                .map(|i| i.0)
                .filter(|_| wearer_sample.is_some()),
            interactee_released: interactee.as_ref().map(|(p, _)| p.as_slice()),
            interactee_confidence: interactee.as_ref().and_then(|(_, c)| c.as_deref()),
            interactee_body_id: resampled.ids.and_then(|i| i.1),
            keypoints: &keypoints,
            homography: &hmsg,
            scene: Some((seq_scene.name(), &scene)),
            jpeg: jpeg_bytes.as_deref(),
        };
        writer.write_frame(&rec)?;
    }
    if undefined > gaps {
        warnings.push(format!(
            "{} frame(s) where the wearer's shoulders give no person-centric frame",
            undefined - gaps
        ));
    }
    let wearer_choice = resampled.ids.map(|(id, other)| WearerChoice {
        body_id: id,
        interactee_id: other,
        rule: if opts.wearer_override.is_some() {
            "override".into()
        } else {
            "sync-correlation".into()
        },
        score: estimate.as_ref().and_then(|e| e.1),
        detail: estimate.as_ref().map(|e| e.2.clone()).unwrap_or_default(),
    });
    let rel_video = video
        .strip_prefix(&seq.dir)
        .unwrap_or(&video)
        .display()
        .to_string();
    let meta = SequenceMeta {
        sequence: name.to_string(),
        capture: seq.capture,
        activity,
        frames: n as u32,
        fps,
        image_width: size.0,
        image_height: size.1,
        has_interactee_3d: resampled.interactee.is_some(),
        has_images: opts.images,
        homography_layout: "recomputed-dis-dlt".into(),
        scene_extractor: Some(seq_scene.name().to_string()),
        scene_dim: Some(seq_scene.dim() as u32),
        openpose_scale: op_scale.to_string(),
        wearer: wearer_choice.clone(),
        source_hashes: hashes,
        warnings: warnings.clone(),
        tool_version: you2me_core::TOOL_VERSION.to_string(),
        sync: Some(SyncInfo {
            offset_s: sync.offset_s,
            rate: sync.rate,
            method: if estimate.is_some() {
                "estimated".into()
            } else {
                "override".into()
            },
            confidence: estimate.as_ref().map(|e| e.0.confidence),
            peak_ratio: estimate.as_ref().map(|e| e.0.peak_ratio),
            video: rel_video,
            video_frames: n_video as u32,
            first_video_frame: first as u32,
        }),
    };
    writer.finish(&meta)?;
    Ok(ManifestEntry {
        sequence: name.to_string(),
        capture: seq.capture,
        activity,
        frames: n as u32,
        file: String::new(),
        sha256: String::new(),
        input_hash: String::new(),
        wearer: wearer_choice,
        warnings,
        release_name: None,
    })
}

/// (estimate, wearer margin, detail) of an estimated alignment; `None` for overrides.
type Estimate = Option<(SyncEstimate, Option<f64>, String)>;

fn check_skeleton_size(path: &Path) -> Result<()> {
    let md = std::fs::metadata(path).map_err(|e| IngestError::io(path, e))?;
    if md.len() > MAX_SKELETON_CSV_BYTES {
        return Err(IngestError::parse(
            path,
            format!(
                "{} bytes: larger than the limit of {MAX_SKELETON_CSV_BYTES}",
                md.len()
            ),
        ));
    }
    Ok(())
}

/// The video's side of the alignment, as the skeleton readers need it.
struct VideoTiming<'a> {
    fps: f64,
    /// Frames in the video.
    frames: usize,
    /// The camera's rotation rate at each frame (from the homographies), which a wearer's
    /// trunk rotation is matched against.
    rotation_rates: &'a [[f64; 3]],
}

/// What a skeleton reader records besides its streams: the inputs' hashes (for resuming) and
/// the warnings for the manifest.
struct Record<'a> {
    hashes: &'a mut BTreeMap<String, String>,
    warnings: &'a mut Vec<String>,
}

fn kinect(
    seq: &SequenceDir,
    raw_dir: &Path,
    video: &VideoTiming,
    opts: &RawOptions,
    record: &mut Record,
) -> Result<(OffsetOverride, Estimate, Resampled)> {
    let (fps, n_video, camera_rates) = (video.fps, video.frames, video.rotation_rates);
    let (hashes, warnings) = (&mut *record.hashes, &mut *record.warnings);
    let wearer_csv = raw_dir.join("kinect_skeleton.csv");
    // every sample checked and hashed; kept: its time and the trunk's integrated rotation
    let first_pass = |p: &Path,
                      hashes: &mut BTreeMap<String, String>,
                      key: &str|
     -> Result<(Vec<f64>, Vec<[f64; 3]>)> {
        check_skeleton_size(p)?;
        hashes.insert(key.into(), crate::file_sha256(p)?);
        let (mut times, mut trunk) = (Vec::new(), Vec::new());
        let mut integrator = you2me_features::TrunkIntegrator::default();
        for sample in you2me_features::KinectCsv::open(p).map_err(|e| feature_err(p, e))? {
            let sample = sample.map_err(|e| feature_err(p, e))?;
            times.push(sample.t_s);
            trunk.push(integrator.push(you2me_features::kinect_trunk_frame(&sample)));
        }
        Ok((times, trunk))
    };
    if !wearer_csv.is_file() {
        return Err(IngestError::parse(
            &wearer_csv,
            "missing: a raw Kinect sequence needs the wearer's skeleton stream",
        ));
    }
    // first pass over the file: the sample times and the trunk's rotation (for the alignment)
    let (times, trunk) = first_pass(&wearer_csv, hashes, "skeleton")?;
    if times.len() < 2 {
        return Err(IngestError::parse(
            &wearer_csv,
            format!("{} sample(s): too few to resample", times.len()),
        ));
    }
    let (sync, estimate) = match opts.offset {
        Some(o) => (o, None),
        None => {
            let e = you2me_features::estimate_offset(camera_rates, fps, &times, &trunk).map_err(
                |e| {
                    IngestError::seq(
                        &seq.name,
                        format!("{e} (give --offset {}=SECONDS to align by hand)", seq.name),
                    )
                },
            )?;
            (
                sync_info(&e),
                Some((
                    e,
                    None,
                    format!(
                        "camera vs trunk rotation: correlation {:.3}, peak ratio {:.2}",
                        e.confidence, e.peak_ratio
                    ),
                )),
            )
        }
    };
    let wearer = Source::KinectCsv(CsvStream::new(&wearer_csv, &times));
    drop((times, trunk));
    let inter_csv = raw_dir.join("kinect_skeleton_interactee.csv");
    let interactee = if inter_csv.is_file() {
        let (times, _) = first_pass(&inter_csv, hashes, "skeleton-interactee")?;
        Some(Source::KinectCsv(CsvStream::new(&inter_csv, &times)))
    } else {
        warnings
            .push("no kinect_skeleton_interactee.csv: the interactee's 3D pose is absent".into());
        None
    };
    let people = Resampled {
        sync,
        fps,
        wearer,
        interactee,
        ids: None,
    };
    let missing = people.interactee_missing(n_video)?;
    if missing > 0 {
        warnings.push(format!(
            "{missing} video frame(s) outside the interactee's stream (NaN)"
        ));
    }
    Ok((sync, estimate, people))
}

fn panoptic(
    seq: &SequenceDir,
    raw_dir: &Path,
    video: &VideoTiming,
    opts: &RawOptions,
    record: &mut Record,
) -> Result<(OffsetOverride, Estimate, Resampled)> {
    let (fps, n_video, camera_rates) = (video.fps, video.frames, video.rotation_rates);
    let (hashes, warnings) = (&mut *record.hashes, &mut *record.warnings);
    let hd = raw_dir.join("hdPose3d");
    if !hd.is_dir() {
        return Err(IngestError::parse(
            &hd,
            "missing: a raw Panoptic sequence needs hdPose3d/body3DScene_{K}.json",
        ));
    }
    // first pass: every file checked and hashed; kept per body: sample times, files and the
    // trunk's rotation (for the alignment)
    let mut tracks = crate::hdpose::HdPoseTracks::read(&hd)?;
    hashes.insert("skeleton".into(), tracks.hash.clone());
    let by_id = &tracks.by_id;
    let unknown_id = |id: i64| {
        IngestError::seq(
            &seq.name,
            format!(
                "--wearer-map gives body id {id}, but the bodies' ids are {:?}",
                by_id.keys().collect::<Vec<_>>()
            ),
        )
    };
    let (wearer_id, sync, estimate) = match (opts.wearer_override, opts.offset) {
        (Some(id), Some(o)) => {
            if !by_id.contains_key(&id) {
                return Err(unknown_id(id));
            }
            (id, o, None)
        }
        _ => {
            // estimate the alignment for every candidate (or the given one)
            let mut results: Vec<(i64, std::result::Result<SyncEstimate, FeatureError>)> =
                Vec::new();
            for (id, track) in by_id {
                if opts.wearer_override.is_some_and(|w| w != *id) {
                    continue;
                }
                results.push((
                    *id,
                    you2me_features::estimate_offset(camera_rates, fps, &track.times, &track.trunk),
                ));
            }
            if let (Some(id), true) = (opts.wearer_override, results.is_empty()) {
                return Err(unknown_id(id));
            }
            // the body whose trunk matches the camera best must be accepted itself: a weaker,
            // unambiguous match of another body is no evidence when the best one was refused
            let best_of = |r: &std::result::Result<SyncEstimate, FeatureError>| match r {
                Ok(e) => Some(e.confidence),
                Err(FeatureError::SyncRefused { best, .. }) => *best,
                Err(_) => None,
            };
            let best = results
                .iter()
                .filter(|(_, r)| best_of(r).is_some())
                .max_by(|a, b| {
                    best_of(&a.1)
                        .unwrap_or(-1.0)
                        .total_cmp(&best_of(&b.1).unwrap_or(-1.0))
                });
            if let Some((id, Err(e))) = best {
                return Err(IngestError::seq(
                    &seq.name,
                    format!(
                        "body {id} turns with the camera best, but its alignment is refused: \
                         {e}; give --offset (and --wearer-map)"
                    ),
                ));
            }
            let mut ok: Vec<(i64, SyncEstimate)> = results
                .iter()
                .filter_map(|(id, r)| r.as_ref().ok().map(|e| (*id, *e)))
                .collect();
            ok.sort_by(|a, b| {
                b.1.confidence
                    .total_cmp(&a.1.confidence)
                    .then(a.0.cmp(&b.0))
            });
            let Some(&(best_id, best)) = ok.first() else {
                let why: Vec<String> = results
                    .iter()
                    .map(|(id, r)| {
                        format!(
                            "body {id}: {}",
                            r.as_ref().err().map(|e| e.to_string()).unwrap_or_default()
                        )
                    })
                    .collect();
                return Err(IngestError::seq(&seq.name, format!("no body's trunk turns with the camera ({}); give --offset and --wearer-map", why.join("; "))));
            };
            let second = ok.get(1).map(|x| x.1.confidence);
            let margin = second.map(|s| best.confidence - s);
            if opts.wearer_override.is_none() && margin.is_some_and(|m| m < MIN_WEARER_MARGIN) {
                return Err(IngestError::seq(
                    &seq.name,
                    format!(
                        "ambiguous wearer: bodies {} and {} correlate {:.3} and {:.3} with the camera (margin below {MIN_WEARER_MARGIN}); give --wearer-map",
                        best_id,
                        ok[1].0,
                        best.confidence,
                        ok[1].1.confidence
                    ),
                ));
            }
            let sync = opts.offset.unwrap_or(sync_info(&best));
            let detail = format!(
                "camera vs trunk rotation: correlation {:.3}, peak ratio {:.2}; next body {}",
                best.confidence,
                best.peak_ratio,
                second
                    .map(|s| format!("{s:.3}"))
                    .unwrap_or_else(|| "none".into())
            );
            let est = if opts.offset.is_some() {
                None
            } else {
                Some((best, margin.or(Some(best.confidence)), detail))
            };
            (best_id, sync, est)
        }
    };
    // the interactee: the other body present in most frames
    let interactee_id = by_id
        .iter()
        .filter(|(id, _)| **id != wearer_id)
        .max_by_key(|(id, t)| (t.times.len(), std::cmp::Reverse(**id)))
        .map(|(id, _)| *id);
    let mut stream_of = |id: i64| {
        tracks
            .stream(id)
            .ok_or_else(|| IngestError::seq(&seq.name, format!("internal: body {id} has no track")))
    };
    let wearer = Source::Panoptic(stream_of(wearer_id)?);
    let interactee = interactee_id
        .map(&mut stream_of)
        .transpose()?
        .map(Source::Panoptic);
    let people = Resampled {
        sync,
        fps,
        wearer,
        interactee,
        ids: Some((wearer_id, interactee_id)),
    };
    if interactee_id.is_some() {
        let missing = people.interactee_missing(n_video)?;
        if missing > 0 {
            warnings.push(format!(
                "{missing} video frame(s) without the interactee's body (NaN)"
            ));
        }
    } else {
        warnings.push("only one body in hdPose3d: the interactee's 3D pose is absent".into());
    }
    Ok((sync, estimate, people))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stream_interpolates_and_refuses_gaps() {
        let s = Stream::new(
            vec![0.0, 1.0, 2.0, 10.0],
            vec![
                vec![0.0, 1.0],
                vec![2.0, 0.5],
                vec![4.0, 1.0],
                vec![0.0, 1.0],
            ],
        );
        assert_eq!(s.at(0.5, &[]), Some(vec![1.0, 0.75]));
        assert_eq!(s.at(0.5, &[1]), Some(vec![1.0, 0.5]));
        assert_eq!(s.at(2.0, &[]), Some(vec![4.0, 1.0]));
        assert_eq!(s.at(-0.1, &[]), None);
        assert_eq!(s.at(5.0, &[]), None, "8 s gap > 2.5 x the median interval");
        assert_eq!(s.at(10.1, &[]), None);
    }

    #[test]
    fn a_csv_read_as_queried_answers_as_the_whole_stream() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("k.csv");
        let mut text = String::from("timestamp_s");
        for j in 0..25 {
            text.push_str(&format!(",joint{j}_x,joint{j}_y,joint{j}_z"));
        }
        text.push('\n');
        // 30 Hz with a 1 s dropout after sample 20
        let times: Vec<f64> = (0..60)
            .map(|i| i as f64 / 30.0 + if i > 20 { 1.0 } else { 0.0 })
            .collect();
        for (i, t) in times.iter().enumerate() {
            text.push_str(&format!("{t}"));
            for k in 0..75 {
                text.push_str(&format!(",{}", (i * 7 + k) as f64 * 0.01));
            }
            text.push_str("\r\n");
        }
        std::fs::write(&p, text).unwrap();
        let samples = you2me_features::read_kinect_csv(&p).unwrap();
        let held = Stream::new(times.clone(), samples.iter().map(kinect_row).collect());
        let csv = CsvStream::new(&p, &times);
        // forward, on samples, inside the gap, outside, then backwards (the file is reopened)
        let mut queries: Vec<f64> = (-3..120).map(|i| i as f64 / 45.0).collect();
        queries.extend([times[5], times[40], 0.1, 2.5, 0.0]);
        for q in queries {
            assert_eq!(csv.at(q).unwrap(), held.at(q, &[]), "query {q}");
        }
    }

    #[test]
    fn video_discovery_wants_exactly_one() {
        let d = tempfile::tempdir().unwrap();
        assert!(find_video(d.path())
            .unwrap_err()
            .to_string()
            .contains("no video"));
        std::fs::write(d.path().join("GOPR0001.MP4"), b"x").unwrap();
        assert_eq!(find_video(d.path()).unwrap(), d.path().join("GOPR0001.MP4"));
        std::fs::write(d.path().join("b.mov"), b"x").unwrap();
        assert!(find_video(d.path())
            .unwrap_err()
            .to_string()
            .contains("2 video files"));
    }
}
