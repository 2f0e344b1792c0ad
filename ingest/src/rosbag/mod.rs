//! ROS 2 bags (`.db3` and `.mcap` storage) into one sequence MCAP.
//!
//! A bag holds the ego video (`sensor_msgs/msg/CompressedImage` or `sensor_msgs/msg/Image`)
//! and a body tracker's skeletons (`visualization_msgs/msg/MarkerArray`, one namespace per
//! person, or `geometry_msgs/msg/PoseArray`, one message per person) on one clock, so no
//! offset has to be estimated: the skeletons are resampled at the image times. Joints are
//! Kinect v2's 25 in their order (markers sorted by id within a namespace, poses in order),
//! in metres, in the Kinect camera frame (x left, y up, z forward) or an optical frame
//! (x right, y down, z forward).
//!
//! Raw bytes come from `rosbags-rs` (`.db3`; its own CDR decoding is wrong, so it is not used)
//! or from the `mcap` crate (`.mcap`); payloads are decoded by the bounded CDR reader below
//! in the Humble-and-later message layouts (Foxy's shorter Marker is tried second). The `cdr`
//! crate is not used: it allocates a string's length before checking it against the payload.

use crate::error::feature_err;
use crate::error::{IngestError, Result};
use crate::level::{Leveller, RollFit, SequenceLevels};
use crate::raw::OpenPoseFiles;
use crate::spilled::{SpillBuilder, SpilledStream};
use crate::{jpeg, openpose};
use opencv::core::{Mat, Vector};
use opencv::prelude::*;
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use you2me_core::format::{FrameRecord, HomographyMsg, SequenceMeta, SequenceWriter};
use you2me_core::manifest::{hex, Manifest, ManifestEntry};
use you2me_core::sequence::validate_sequence_name;
use you2me_core::skeleton::{kinect_release_normalise, Pose};
use you2me_core::{Activity, Capture, ReleasedPose};
use you2me_features::HomographyOptions;

mod cdr;
mod decode;
pub(crate) use cdr::*;
pub use decode::*;

/// Largest message payload accepted (a 1080p raw BGR image is 6.2 MB).
pub const MAX_MESSAGE_BYTES: usize = 64 << 20;
/// Joints per skeleton (Kinect v2).
pub const JOINTS: usize = 25;

/// Frame of the skeleton coordinates in the bag.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SkeletonFrame {
    /// Kinect camera space: x left (seen from the sensor), y up, z forward.
    #[default]
    Kinect,
    /// ROS optical frame: x right, y down, z forward.
    Optical,
}

/// Which topics and namespaces hold what.
#[derive(Debug, Clone, Default)]
pub struct BagOptions {
    /// Sequence name (with an activity token) of the output.
    pub sequence: String,
    pub video_topic: String,
    pub skeleton_topic: String,
    /// A second topic for the interactee (PoseArray bags); MarkerArray bags use a namespace.
    pub interactee_topic: Option<String>,
    pub wearer_ns: Option<String>,
    pub interactee_ns: Option<String>,
    pub frame: SkeletonFrame,
    /// OpenPose run on the bag's images (frame = 0-based image index).
    pub openpose: Option<PathBuf>,
    pub images: bool,
    /// The s_t extractor (imported rows are indexed by image, 0-based).
    pub scene: crate::scene::Scene,
    /// Level each skeleton stream by its floor's estimated normal (`crate::level`).
    pub level_kinect: bool,
}

/// One message of a bag.
struct BagMessage<'a> {
    topic: &'a str,
    /// The message type, e.g. `sensor_msgs/msg/Image`.
    kind: &'a str,
    log_ns: u64,
    data: &'a [u8],
}

/// The storage file(s) of a bag given as a folder (with metadata.yaml) or as one file.
fn storage_of(bag: &Path) -> Result<(bool, PathBuf)> {
    let is_ext = |p: &Path, e: &str| p.extension().is_some_and(|x| x.eq_ignore_ascii_case(e));
    if bag.is_file() {
        if is_ext(bag, "mcap") {
            return Ok((true, bag.to_path_buf()));
        }
        if is_ext(bag, "db3") {
            return Ok((
                false,
                bag.parent().map(Path::to_path_buf).unwrap_or_default(),
            ));
        }
        return Err(IngestError::parse(
            bag,
            "not a ROS 2 bag: expected a bag folder, a .db3 or a .mcap file",
        ));
    }
    let entries: Vec<PathBuf> = std::fs::read_dir(bag)
        .map_err(|e| IngestError::io(bag, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    let mut mcaps: Vec<&PathBuf> = entries.iter().filter(|p| is_ext(p, "mcap")).collect();
    mcaps.sort();
    if entries.iter().any(|p| is_ext(p, "db3")) {
        return Ok((false, bag.to_path_buf()));
    }
    match mcaps.as_slice() {
        [one] => Ok((true, (*one).clone())),
        [] => Err(IngestError::parse(
            bag,
            "no .db3 or .mcap storage file in the bag folder",
        )),
        _ => Err(IngestError::parse(
            bag,
            "several .mcap files in the bag folder: split bags are not supported; give one file",
        )),
    }
}

/// Call `f` for every message of the named topics, in storage order; returns topic -> type.
fn for_each_message(
    bag: &Path,
    topics: &[&str],
    mut f: impl FnMut(BagMessage<'_>) -> Result<()>,
) -> Result<BTreeMap<String, String>> {
    let (is_mcap, storage) = storage_of(bag)?;
    let mut types = BTreeMap::new();
    let check = |topic: &str, len: usize| -> Result<()> {
        if len > MAX_MESSAGE_BYTES {
            return Err(IngestError::parse(
                &storage,
                format!("a message on {topic} has {len} bytes (limit {MAX_MESSAGE_BYTES})"),
            ));
        }
        Ok(())
    };
    if is_mcap {
        you2me_core::format::for_each_mcap_message(
            &storage,
            |topic, schema, log_ns, data| -> Result<()> {
                if !topics.contains(&topic) {
                    return Ok(());
                }
                types
                    .entry(topic.to_string())
                    .or_insert_with(|| schema.to_string());
                check(topic, data.len())?;
                f(BagMessage {
                    topic,
                    kind: schema,
                    log_ns,
                    data,
                })
            },
        )?;
    } else {
        let db_err =
            |e: rosbags_rs::ReaderError| IngestError::parse(&storage, format!("ROS 2 bag: {e}"));
        let mut reader = rosbags_rs::Reader::new(&storage).map_err(db_err)?;
        reader.open().map_err(db_err)?;
        for t in reader.topics() {
            if topics.contains(&t.name.as_str()) {
                types.insert(t.name.clone(), t.message_type.clone());
            }
        }
        for t in topics {
            if !types.contains_key(*t) {
                return Err(IngestError::parse(
                    bag,
                    format!(
                        "topic {t} is not in the bag (topics: {})",
                        reader
                            .topics()
                            .iter()
                            .map(|t| t.name.clone())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ));
            }
        }
        let wanted: Vec<rosbags_rs::Connection> = reader
            .connections()
            .iter()
            .filter(|c| topics.contains(&c.topic.as_str()))
            .cloned()
            .collect();
        if !wanted.is_empty() {
            for msg in reader
                .messages_filtered(Some(&wanted), None, None)
                .map_err(db_err)?
            {
                let msg = msg.map_err(db_err)?;
                check(&msg.topic, msg.data.len())?;
                let kind = types.get(&msg.topic).map(String::as_str).unwrap_or("");
                f(BagMessage {
                    topic: &msg.topic,
                    kind,
                    log_ns: msg.timestamp,
                    data: &msg.data,
                })?;
            }
        }
    }
    for t in topics {
        if !types.contains_key(*t) {
            return Err(IngestError::parse(
                bag,
                format!("topic {t} is not in the bag"),
            ));
        }
    }
    Ok(types)
}

/// Ingest one bag into `<out>/kinect/<sequence>.mcap` and add it to `<out>/manifest.json`.
pub fn ingest_bag(bag: &Path, out: &Path, opts: &BagOptions) -> Result<ManifestEntry> {
    validate_sequence_name(&opts.sequence)
        .map_err(|e| IngestError::Usage(format!("--sequence: {e}")))?;
    let name = opts.sequence.as_str();
    let activity = Activity::from_sequence_name(name)
        .ok_or_else(|| IngestError::Usage(format!("--sequence {name}: no activity token (convo, patty/hand, catch, sport/sports) in the name")))?;
    let (_, storage) = storage_of(bag)?;
    let mut topics = vec![opts.video_topic.as_str(), opts.skeleton_topic.as_str()];
    if let Some(t) = &opts.interactee_topic {
        topics.push(t.as_str());
    }
    let mut warnings = Vec::new();

    // Pass 1: skeletons, image times, and the homographies of the 100x100 grey frames, paired
    // as they come (one batch of frames in memory, 9 numbers per frame kept).
    let mut image_times: Vec<f64> = Vec::new();
    let homography_opts = HomographyOptions::default();
    let mut pair_stream = you2me_features::PairStream::new(&homography_opts);
    let mut size: Option<(u32, u32)> = None;
    // every key (MarkerArray namespace or topic) seen, with its valid samples' rows spilled
    // to a temporary file: memory keeps their times
    let mut samples: BTreeMap<String, SpillBuilder> = BTreeMap::new();
    let mut skeleton_messages = 0usize;
    let mut hasher = Sha256::new();
    for_each_message(bag, &topics, |m| {
        hasher.update(m.topic.as_bytes());
        hasher.update(m.log_ns.to_le_bytes());
        hasher.update(m.data);
        if m.topic == opts.video_topic {
            let (t, (w, h), grey) =
                grey100_of_image(m.kind, m.data, m.log_ns, image_times.len(), &storage)?;
            match size {
                None => size = Some((w, h)),
                Some(s) if s != (w, h) => {
                    return Err(IngestError::parse(
                        &storage,
                        format!(
                            "image {}: {w}x{h}, earlier images are {}x{}",
                            image_times.len(),
                            s.0,
                            s.1
                        ),
                    ));
                }
                _ => {}
            }
            if image_times.last().is_some_and(|&p| t <= p) {
                return Err(IngestError::parse(
                    &storage,
                    format!(
                        "image {}: time {t:.6} s does not increase",
                        image_times.len()
                    ),
                ));
            }
            pair_stream
                .push(grey)
                .map_err(|e| feature_err(&storage, e))?;
            image_times.push(t);
        } else {
            skeleton_messages += 1;
            for (key, t, pose) in decode_skeletons(
                m.kind,
                m.topic,
                m.data,
                m.log_ns,
                opts.frame,
                skeleton_messages,
                &storage,
            )? {
                let stream = match samples.entry(key) {
                    std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
                    std::collections::btree_map::Entry::Vacant(e) => {
                        e.insert(SpillBuilder::new(3 * JOINTS)?)
                    }
                };
                if let Some(pose) = pose {
                    let row: Vec<f64> = pose.iter().flatten().copied().collect();
                    stream.push(t, &row)?;
                }
            }
        }
        Ok(())
    })?;
    let n = image_times.len();
    if n < 2 {
        return Err(IngestError::parse(
            bag,
            format!(
                "{} image(s) on {}: too few for a sequence",
                n, opts.video_topic
            ),
        ));
    }
    // which stream is whom
    let keys: Vec<String> = samples.keys().cloned().collect();
    let (wearer_key, interactee_key) = match &opts.interactee_topic {
        Some(t) => (opts.skeleton_topic.clone(), Some(t.clone())),
        None if keys.len() == 1 && keys[0] == opts.skeleton_topic => {
            (opts.skeleton_topic.clone(), None)
        }
        None => {
            let w = match &opts.wearer_ns {
                Some(ns) if keys.contains(ns) => ns.clone(),
                Some(ns) => {
                    return Err(IngestError::Usage(format!(
                        "--wearer-ns {ns}: the MarkerArray namespaces are {}",
                        keys.join(", ")
                    )))
                }
                None if keys.len() == 1 => keys[0].clone(),
                None => {
                    return Err(IngestError::Usage(format!(
                    "the MarkerArray holds namespaces {}: give --wearer-ns (and --interactee-ns)",
                    keys.join(", ")
                )))
                }
            };
            let i = match &opts.interactee_ns {
                Some(ns) if keys.contains(ns) => Some(ns.clone()),
                Some(ns) => {
                    return Err(IngestError::Usage(format!(
                        "--interactee-ns {ns}: the MarkerArray namespaces are {}",
                        keys.join(", ")
                    )))
                }
                None => {
                    let others: Vec<&String> = keys.iter().filter(|k| **k != w).collect();
                    match others.as_slice() {
                        [one] => Some((*one).clone()),
                        [] => None,
                        _ => {
                            return Err(IngestError::Usage(format!(
                                "the MarkerArray holds namespaces {}: give --interactee-ns",
                                keys.join(", ")
                            )))
                        }
                    }
                }
            };
            (w, i)
        }
    };
    let mut stream_of = |key: &str| -> Result<SpilledStream> {
        match samples.remove(key) {
            Some(b) => b.finish(),
            None => SpilledStream::empty(),
        }
    };
    // each image's poses are interpolated when the image is written, not kept for the sequence
    let pose_at = |s: &SpilledStream, i: usize| -> Result<Option<Pose>> {
        Ok(s.at(image_times[i], &[])?.map(|r| {
            kinect_release_normalise(
                &r.chunks_exact(3)
                    .map(|c| [c[0], c[1], c[2]])
                    .collect::<Vec<_>>(),
            )
        }))
    };
    let wearer = stream_of(&wearer_key)?;
    let interactee = interactee_key.as_ref().map(|k| stream_of(k)).transpose()?;
    drop(samples);
    // one pass over the image times: the first and last inside the wearer's stream, and the
    // gaps between them
    let mut inside: Option<(usize, usize)> = None;
    let mut covered = 0usize;
    for i in 0..n {
        if pose_at(&wearer, i)?.is_some() {
            inside = Some((inside.map_or(i, |x| x.0), i));
            covered += 1;
        }
    }
    let Some((first, last)) = inside else {
        return Err(IngestError::parse(
            bag,
            format!("no image time falls inside the wearer's skeleton stream ({wearer_key})"),
        ));
    };
    if first > 0 || last + 1 < n {
        warnings.push(format!(
            "images {first}..{last} of {n} lie inside the skeleton stream; the others are dropped"
        ));
    }
    let gaps = (last + 1 - first) - covered;
    if gaps > 0 {
        warnings.push(format!(
            "{gaps} frame(s) fall into gaps of the wearer's skeleton stream (scored as invalid)"
        ));
    }
    if interactee.is_none() {
        warnings.push("no interactee skeleton: the interactee's 3D pose is absent".into());
    }
    let (pairs, _) = pair_stream.finish().map_err(|e| feature_err(&storage, e))?;
    let mut dts: Vec<f64> = image_times.windows(2).map(|w| w[1] - w[0]).collect();
    dts.sort_by(f64::total_cmp);
    // to a millihertz: stamps in integer nanoseconds make 30 Hz come out as 30.00003
    let fps = (1000.0 / dts[dts.len() / 2]).round() / 1000.0;

    let mut op_hasher = Sha256::new();
    let detections = match &opts.openpose {
        Some(dir) => {
            if !dir.is_dir() {
                return Err(IngestError::parse(dir, "--openpose: not a folder"));
            }
            OpenPoseFiles::read(dir, first as u32..=last as u32, &mut op_hasher)?
        }
        None => {
            warnings.push("no --openpose folder: the interactee is never detected".into());
            None
        }
    };
    let op_scale = detections
        .as_ref()
        .map_or(openpose::scale_of(0.0, false), |d| d.scale);

    // The levelling of each skeleton stream, from the images the sequence keeps.
    let leveller = |s: &SpilledStream, who: &str| -> Result<Leveller> {
        let mut fit = RollFit::default();
        for i in first..=last {
            if let Some(p) = pose_at(s, i)? {
                fit.add(&ReleasedPose::new(p));
            }
        }
        fit.finish().ok_or_else(|| {
            IngestError::parse(
                bag,
                format!("the {who}'s stream: {}", crate::level::UNLEVELLABLE),
            )
        })
    };
    let levels = if opts.level_kinect {
        SequenceLevels {
            wearer: Some(leveller(&wearer, "wearer")?),
            interactee: interactee
                .as_ref()
                .map(|s| leveller(s, "interactee"))
                .transpose()?,
        }
    } else {
        SequenceLevels::default()
    };

    // Pass 2: frames into the MCAP, decoding the images again for the scene feature and the
    // pass-through, so decoded pixels are never all in memory (the storage itself is: an
    // outside MCAP is read whole by `for_each_mcap_message`).
    let target = out
        .join(Capture::Kinect.name())
        .join(format!("{name}.mcap"));
    std::fs::create_dir_all(out.join(Capture::Kinect.name()))
        .map_err(|e| IngestError::io(out, e))?;
    let seq_scene = opts.scene.for_sequence(name, n)?;
    let mut writer = SequenceWriter::create(&target, Capture::Kinect, fps)?;
    let (w, h) = size.unwrap_or((0, 0));
    let nan = ReleasedPose::missing(JOINTS);
    let mut index = 0usize;
    for_each_message(bag, &[opts.video_topic.as_str()], |m| {
        let i = index;
        index += 1;
        if i < first || i > last {
            return Ok(());
        }
        let (_, img, jpeg_bytes) = decode_image(m.kind, m.data, m.log_ns, i, &storage)?;
        let k = (i - first + 1) as u32;
        let frame_err = |e: String| IngestError::parse(&storage, format!("image {i}: {e}"));
        let scene = seq_scene.of_frame(i, None, Some(&img))?;
        let pass = if opts.images {
            Some(match jpeg_bytes {
                Some(b) => b,
                None => jpeg::encode_bgr(&img).map_err(frame_err)?,
            })
        } else {
            None
        };
        let det = match &detections {
            Some(d) => d.detection(i as u32)?,
            None => None,
        };
        let keypoints = openpose::keypoints_msg(det.as_ref(), op_scale, k, w, h);
        let hmsg = HomographyMsg {
            frame: k,
            source: "recomputed".into(),
            values: you2me_features::stack_from_pairs(&pairs, i + 1),
        };
        // Skeletons come normalised as the release's Kinect poses.
        let wearer_pose = pose_at(&wearer, i)?.map(|p| levels.wearer(ReleasedPose::new(p)));
        let interactee_pose = interactee
            .as_ref()
            .map(|s| pose_at(s, i).map(|p| p.map(|p| levels.interactee(ReleasedPose::new(p)))))
            .transpose()?;
        let rec = FrameRecord {
            frame: k,
            wearer_released: wearer_pose.as_ref().unwrap_or(&nan),
            wearer_confidence: None,
            wearer_body_id: None,
            interactee_released: interactee_pose.as_ref().map(|p| p.as_ref().unwrap_or(&nan)),
            interactee_confidence: None,
            interactee_body_id: None,
            keypoints: &keypoints,
            homography: &hmsg,
            scene: Some((seq_scene.name(), &scene)),
            jpeg: pass.as_deref(),
        };
        writer.write_frame(&rec)?;
        Ok(())
    })?;
    let frames = (last - first + 1) as u32;
    let mut source_hashes = BTreeMap::new();
    source_hashes.insert("bag".to_string(), hex(&hasher.finalize()));
    if detections.is_some() {
        source_hashes.insert("openpose".to_string(), hex(&op_hasher.finalize()));
    }
    let meta = SequenceMeta {
        sequence: name.to_string(),
        capture: Capture::Kinect,
        activity,
        frames,
        fps,
        image_width: w,
        image_height: h,
        has_interactee_3d: interactee.is_some(),
        has_images: opts.images,
        homography_layout: "recomputed-dis-dlt".into(),
        scene_extractor: Some(seq_scene.name().to_string()),
        scene_dim: Some(seq_scene.dim() as u32),
        openpose_scale: op_scale.to_string(),
        wearer: None,
        source_hashes,
        warnings: warnings.clone(),
        tool_version: you2me_core::TOOL_VERSION.to_string(),
        sync: None,
        levelled: levels.record(),
    };
    writer.finish(&meta)?;

    let rel = format!("{}/{name}.mcap", Capture::Kinect.name());
    let entry = ManifestEntry {
        sequence: name.to_string(),
        capture: Capture::Kinect,
        activity,
        frames,
        file: rel,
        sha256: crate::file_sha256(&target)?,
        input_hash: String::new(),
        wearer: None,
        warnings,
        release_name: None,
    };
    let manifest_path = out.join("manifest.json");
    let mut manifest = if manifest_path.exists() {
        Manifest::read(&manifest_path)?
    } else {
        Manifest::default()
    };
    manifest.tool_version = you2me_core::TOOL_VERSION.to_string();
    if manifest.release_root.is_empty() {
        manifest.release_root = bag.display().to_string();
    }
    manifest
        .sequences
        .retain(|e| !(e.capture == Capture::Kinect && e.sequence == name));
    manifest.sequences.push(entry.clone());
    manifest
        .sequences
        .sort_by(|a, b| (a.capture, &a.sequence).cmp(&(b.capture, &b.sequence)));
    manifest.write(&manifest_path)?;
    Ok(entry)
}

#[cfg(test)]
mod tests;
