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
//! the homographies against the wearer's trunk rotation rates: yaw, pitch and roll), unless
//! `--offset` gives the alignment.
//! For Panoptic the wearer is the body whose trunk turns with the camera. Skeletons are
//! resampled at the video frames by linear interpolation; the sequence covers the video
//! frames inside the skeleton stream. Two passes over the video: one for the homographies
//! (needed before anything can be aligned), one streaming frames into the MCAP, so memory does
//! not grow with the video's length beyond the per-frame features.

use crate::clock::*;
use crate::error::{feature_err, IngestError, Result};
use crate::level::{RollFit, SequenceLevels};
use crate::release::SequenceDir;
use crate::{jpeg, openpose, text};
use opencv::prelude::*;
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use you2me_core::format::{
    FrameRecord, HomographyMsg, SequenceMeta, SequenceWriter, SyncInfo, SyncMethod, WearerChoice,
};
use you2me_core::manifest::{hex, ManifestEntry};
use you2me_core::skeleton::{kinect_release_normalise, Pose};
use you2me_core::{Activity, Capture, ReleasedPose};
use you2me_features::{FeatureError, HomographyOptions, SyncEstimate, VideoReader};

mod align;
mod resample;
mod streams;
pub(crate) use align::*;
pub(crate) use resample::*;
pub(crate) use streams::*;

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
    /// Level each Kinect skeleton stream (`crate::level`), after resampling.
    pub level_kinect: bool,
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
    if opts.level_kinect {
        // only then, so that the hashes of unlevelled sequences stay what they were
        h.update(b"|level-kinect");
    }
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

    // The levelling of each Kinect stream, from the frames the sequence keeps.
    let levels = if opts.level_kinect && !resampled.panoptic() {
        let (mut wearer, mut interactee) = (RollFit::default(), RollFit::default());
        for v in first..=last {
            if let Some((p, _)) = resampled.wearer(v)? {
                wearer.add(&ReleasedPose::new(p));
            }
            if let Some((p, _)) = resampled.interactee(v)? {
                interactee.add(&ReleasedPose::new(p));
            }
        }
        let estimate = |fit: RollFit, who: &str| {
            fit.finish().ok_or_else(|| {
                IngestError::seq(
                    name,
                    format!("the {who}'s stream: {}", crate::level::UNLEVELLABLE),
                )
            })
        };
        SequenceLevels {
            wearer: Some(estimate(wearer, "wearer")?),
            interactee: match resampled.interactee.is_some() {
                true => Some(estimate(interactee, "interactee")?),
                false => None,
            },
        }
    } else {
        SequenceLevels::default()
    };

    // Pass 2: stream the frames into the MCAP.
    let seq_scene = opts.scene.for_sequence(name, n_video)?;
    let mut writer = SequenceWriter::create(out_file, seq.capture, fps)?;
    let joints = seq.capture.joint_set().len();
    let nan_pose = ReleasedPose::missing(joints);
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
        // Resampled skeletons are in the release's convention (`resample` normalises Kinect).
        let wearer_sample = resampled
            .wearer(v)?
            .map(|(p, c)| (levels.wearer(ReleasedPose::new(p)), c));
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
        let interactee = resampled
            .interactee(v)?
            .map(|(p, c)| (levels.interactee(ReleasedPose::new(p)), c));
        let rec = FrameRecord {
            frame: k,
            wearer_released: wearer_sample.as_ref().map_or(&nan_pose, |(p, _)| p),
            wearer_confidence: wearer_conf,
            wearer_body_id: resampled
                .ids
                .map(|i| i.0)
                .filter(|_| wearer_sample.is_some()),
            interactee_released: interactee.as_ref().map(|(p, _)| p),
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
                SyncMethod::Estimated
            } else {
                SyncMethod::Override
            },
            confidence: estimate.as_ref().map(|e| e.0.confidence),
            peak_ratio: estimate.as_ref().map(|e| e.0.peak_ratio),
            video: rel_video,
            video_frames: n_video as u32,
            first_video_frame: first as u32,
        }),
        levelled: levels.record(),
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

#[cfg(test)]
mod tests;
