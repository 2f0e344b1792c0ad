//! One sequence folder of the public release, read exactly as shipped and written as MCAP.

use crate::error::{IngestError, Result};
use crate::level::{Leveller, RollFit, SequenceLevels};
use crate::numbered::NumberedFiles;
use crate::{homography, jpeg, openpose, panoptic, text};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use you2me_core::format::{FrameRecord, HomographyMsg, SequenceMeta, SequenceWriter, WearerChoice};
use you2me_core::manifest::{hex, ManifestEntry};
use you2me_core::skeleton::{unflatten, Pose};
use you2me_core::{Activity, Capture, ReleasedPose, RELEASE_FPS};

/// A sequence folder found under a release root.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct SequenceDir {
    pub capture: Capture,
    /// The output name (`you2me_core::sequence::output_sequence_name` of the folder's).
    pub name: String,
    pub dir: PathBuf,
    /// The folder's own name, when it differs from `name`.
    pub release_name: Option<String>,
}

/// Options of one sequence's ingest.
#[derive(Debug, Clone, Default)]
pub struct SequenceOptions {
    /// Override of the Panoptic wearer: body id.
    pub wearer_override: Option<i64>,
    /// Pass JPEG frames into the MCAP (`foxglove.CompressedImage`).
    pub images: bool,
    /// Compute the homography stacks from the frames instead of reading the shipped files.
    pub recompute_homography: bool,
    /// The s_t extractor.
    pub scene: crate::scene::Scene,
    /// Turn each Kinect skeleton stream so that the floor's estimated normal is the capture's
    /// up (`crate::level`).
    pub level_kinect: bool,
}

struct Hasher {
    groups: BTreeMap<String, Sha256>,
}

impl Hasher {
    fn new() -> Self {
        Hasher {
            groups: BTreeMap::new(),
        }
    }
    fn add(&mut self, group: &str, name: &str, bytes: &[u8]) {
        let g = self.groups.entry(group.to_string()).or_default();
        g.update(name.as_bytes());
        g.update((bytes.len() as u64).to_le_bytes());
        g.update(bytes);
    }
    fn add_file(&mut self, group: &str, path: &Path, limit: u64) -> Result<Vec<u8>> {
        let bytes = text::read_limited(path, limit)?;
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_default();
        self.add(group, &name, &bytes);
        Ok(bytes)
    }
}

/// Hash every input file of a sequence (to skip unchanged sequences on a rerun).
pub fn input_hash(seq: &SequenceDir, opts: &SequenceOptions) -> Result<String> {
    let mut h = Sha256::new();
    h.update(
        format!(
            "{:?}|{}|{:?}|{}|{}|{}",
            seq.capture,
            seq.name,
            opts.wearer_override,
            opts.images,
            opts.recompute_homography,
            opts.scene.fingerprint(&seq.name)
        )
        .as_bytes(),
    );
    if opts.level_kinect {
        // only then, so that the hashes of unlevelled sequences stay what they were
        h.update(b"|level-kinect");
    }
    h.update(you2me_core::TOOL_VERSION.as_bytes());
    for (sub, prefix, suffix) in inputs(seq.capture) {
        if let Some(files) = NumberedFiles::list(&seq.dir.join(sub), prefix, suffix)? {
            for (n, path) in files.iter() {
                let md = std::fs::metadata(&path).map_err(|e| IngestError::io(&path, e))?;
                // name, size and mtime: a cheap, conservative change detector
                let mtime = md
                    .modified()
                    .ok()
                    .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok());
                h.update(format!("{sub}/{n}|{}|{:?}\n", md.len(), mtime).as_bytes());
            }
        }
    }
    Ok(hex(&h.finalize()))
}

fn inputs(capture: Capture) -> Vec<(&'static str, &'static str, &'static str)> {
    let mut v = vec![
        ("synchronized/frames", "imxx", ".jpg"),
        ("features/homography", "h", ".txt"),
        ("features/openpose/output_json", "imxx", "_keypoints.json"),
    ];
    match capture {
        Capture::Kinect => {
            v.push(("synchronized/gt-egopose", "p", ".txt"));
            v.push(("synchronized/gt-interactee", "pose2_", ".txt"));
        }
        Capture::Panoptic => v.push(("synchronized/gt-skeletons", "body3DScene_", ".json")),
    }
    v
}

/// Read one release sequence and write `out_file` (atomically). Returns the manifest entry
/// (its `file`, `sha256` and `input_hash` are filled by the caller).
pub fn ingest_sequence(
    seq: &SequenceDir,
    out_file: &Path,
    opts: &SequenceOptions,
) -> Result<ManifestEntry> {
    let name = seq.name.as_str();
    let activity = Activity::from_sequence_name(name).ok_or_else(|| {
        IngestError::seq(
            name,
            "no activity token (convo, patty/hand, catch, sport/sports) in the name",
        )
    })?;
    let mut warnings = Vec::new();
    let mut hasher = Hasher::new();

    let frames_dir = seq.dir.join("synchronized/frames");
    let frame_files = NumberedFiles::list(&frames_dir, "imxx", ".jpg")?
        .ok_or_else(|| IngestError::parse(&frames_dir, "folder missing: no frames"))?;
    if frame_files.is_empty() {
        return Err(IngestError::parse(&frames_dir, "no imxx{N}.jpg frames"));
    }
    let n_frames = frame_files.contiguous_from_one()?;

    // Ground truth.
    let (gt_dir, gt_prefix, gt_suffix) = match seq.capture {
        Capture::Kinect => (seq.dir.join("synchronized/gt-egopose"), "p", ".txt"),
        Capture::Panoptic => (
            seq.dir.join("synchronized/gt-skeletons"),
            "body3DScene_",
            ".json",
        ),
    };
    let gt_files = NumberedFiles::list(&gt_dir, gt_prefix, gt_suffix)?
        .ok_or_else(|| IngestError::parse(&gt_dir, "folder missing: no ground truth"))?;
    let n_gt = gt_files.contiguous_from_one()?;
    if n_gt == 0 {
        return Err(IngestError::parse(&gt_dir, "no ground-truth files"));
    }
    let n = n_frames.min(n_gt);
    if n_gt < n_frames {
        warnings.push(format!(
            "ground truth covers frames 1..{n_gt} of {n_frames}; later frames are dropped"
        ));
    } else if n_gt > n_frames {
        warnings.push(format!("ground truth has {n_gt} frames but only {n_frames} images; extra ground truth is dropped"));
    }

    // Two passes, so that memory holds one frame's inputs, not the sequence's: the first reads
    // what needs the whole sequence (every homography file's layout, the OpenPose coordinate
    // scale, the Panoptic tracks and the wearer choice) and keeps a few numbers per frame; the
    // second reads each frame's files again and writes the frame.

    // Homographies: every file checked now, the stacks built frame by frame below.
    let h_dir = seq.dir.join("features/homography");
    let h_files = match NumberedFiles::list(&h_dir, "h", ".txt")? {
        Some(files) => {
            for (_, p) in files.iter() {
                hasher.add_file("homography", &p, text::MAX_TEXT_BYTES)?;
            }
            let missing = (2..=n).filter(|t| !files.contains(t - 2));
            let (count, first) = missing.fold((0usize, None), |(c, f), t| (c + 1, f.or(Some(t))));
            if let Some(first) = first {
                warnings.push(format!("{count} frame(s) without a homography file (identity used), first: frame {first}"));
            }
            files
        }
        None => {
            warnings.push("no features/homography folder: identity homographies".into());
            NumberedFiles::new(&h_dir, "h", ".txt", Vec::new())
        }
    };
    let shipped_layout = homography::check_files(&h_files)?;
    let mut layout = shipped_layout.map(|l| l.name()).unwrap_or("none");
    let expected_layout = match seq.capture {
        Capture::Kinect => homography::Layout::Stacked,
        Capture::Panoptic => homography::Layout::Pairwise,
    };
    if shipped_layout.is_some_and(|l| l != expected_layout) {
        warnings.push(format!(
            "homography layout {layout} differs from the release's usual one for {}",
            seq.capture
        ));
    }

    // Optionally replace the shipped stacks by ones computed from the frames (flow + DLT). The
    // frames are decoded a batch at a time and paired as they come (`PairStream`), so only the
    // pairwise homographies (9 numbers per frame) are kept; each frame's stack is built when
    // the frame is written.
    let recomputed = if opts.recompute_homography {
        use rayon::prelude::*;
        let hopts = you2me_features::HomographyOptions::default();
        let mut pairs = you2me_features::PairStream::new(&hopts);
        let from_frames = |e: you2me_features::FeatureError| {
            IngestError::parse(&frames_dir, format!("homography from frames: {e}"))
        };
        let numbers: Vec<u32> = (1..=n).collect();
        for batch in numbers.chunks(you2me_features::PAIR_BATCH) {
            let greys: Vec<_> = batch
                .par_iter()
                .map(|&k| -> Result<_> {
                    let bytes = text::read_limited(&frame_files.path(k), 64 << 20)?;
                    you2me_features::grey100_from_jpeg(&bytes).map_err(|e| {
                        IngestError::parse(
                            &frames_dir,
                            format!("homography from frames: frame {k}: {e}"),
                        )
                    })
                })
                .collect::<Result<_>>()?;
            for grey in greys {
                pairs.push(grey).map_err(from_frames)?;
            }
        }
        let (pairs, _) = pairs.finish().map_err(from_frames)?;
        layout = "recomputed-dis-dlt";
        Some(pairs)
    } else {
        None
    };
    // The stack of each frame in order, from either source: frame index -> (stack, origin).
    type StackSource<'a> = dyn FnMut(usize) -> Result<(Vec<f64>, &'static str)> + 'a;
    let stacks_in_order = || -> Box<StackSource<'_>> {
        match &recomputed {
            Some(pairs) => Box::new(move |i: usize| {
                Ok((
                    you2me_features::stack_from_pairs(pairs, i + 1),
                    "recomputed",
                ))
            }),
            None => {
                let mut stream = homography::StackStream::with_layout(&h_files, shipped_layout);
                Box::new(move |_| stream.next_frame())
            }
        }
    };

    // The frame size, from the first JPEG header (checked on every frame below).
    let first_size = {
        let p = frame_files.path(1);
        jpeg::jpeg_size(&p, &text::read_limited(&p, 64 << 20)?)?
    };

    // OpenPose: the coordinate scale looks at every detection; the neck's horizontal position
    // is the Panoptic wearer's bearing cue. The detections are read again per frame.
    let op_dir = seq.dir.join("features/openpose/output_json");
    let op_files = NumberedFiles::list(&op_dir, "imxx", "_keypoints.json")?;
    if op_files.is_none() {
        warnings.push("no features/openpose/output_json: the interactee is never detected".into());
    }
    let op_file = |k: u32| op_files.as_ref().and_then(|f| f.get(k));
    let mut op_missing = 0;
    let mut op_max: f64 = 0.0;
    let mut op_any = false;
    let mut neck_raw: Vec<Option<f64>> = Vec::with_capacity(n as usize);
    for k in 1..=n {
        match op_file(k) {
            Some(p) => {
                hasher.add_file("openpose", &p, text::MAX_JSON_BYTES)?;
                let d = openpose::read(&p)?;
                let (max, any) = openpose::scale_evidence(&d);
                op_max = op_max.max(max);
                op_any |= any;
                let neck = &d.keypoints[3..6]; // BODY_25 #1 = Neck
                neck_raw.push((neck[2] > 0.0).then_some(neck[0]));
            }
            None => {
                op_missing += 1;
                neck_raw.push(None);
            }
        }
    }
    if op_files.is_some() && op_missing > 0 {
        warnings.push(format!(
            "{op_missing} frame(s) without an OpenPose file (no detection)"
        ));
    }
    let op_scale = openpose::scale_of(op_max, op_any);
    let neck_x: Vec<Option<f64>> = neck_raw
        .iter()
        .map(|x| {
            x.map(|x| {
                if op_scale == "unit" {
                    x - 0.5
                } else {
                    x / first_size.0 as f64 - 0.5
                }
            })
        })
        .collect();
    drop(neck_raw);

    // Wearer and interactee: Kinect files are read per frame below; Panoptic bodies are
    // tracked now (a few numbers per frame kept) and the wearer's track chosen.
    let mut interactee_files: Option<NumberedFiles> = None;
    let mut panoptic_choice: Option<(panoptic::Tracks, usize)> = None;
    let mut wearer_choice: Option<WearerChoice> = None;
    match seq.capture {
        Capture::Kinect => {
            let i_dir = seq.dir.join("synchronized/gt-interactee");
            match NumberedFiles::list(&i_dir, "pose2_", ".txt")? {
                Some(files) if !files.is_empty() => {
                    let ni = files.contiguous_from_one()?;
                    if ni < n {
                        return Err(IngestError::parse(
                            i_dir.join(format!("pose2_{}.txt", ni + 1)),
                            format!("interactee ground truth ends at frame {ni} of {n}"),
                        ));
                    }
                    interactee_files = Some(files);
                }
                _ => warnings.push("no gt-interactee: the interactee's 3D pose is absent".into()),
            }
        }
        Capture::Panoptic => {
            let mut tracker = panoptic::Tracker::default();
            for k in 1..=n {
                let p = gt_files.path(k);
                hasher.add_file("gt-skeletons", &p, text::MAX_JSON_BYTES)?;
                tracker.push(&panoptic::read_scene(&p)?);
            }
            let tracks = tracker.tracks;
            let mut camera_yaw = Vec::with_capacity(n as usize);
            let mut next_stack = stacks_in_order();
            for i in 0..n as usize {
                camera_yaw.push(panoptic::camera_yaw_rate(&next_stack(i)?.0));
            }
            drop(next_stack);
            let (w, choice) = match opts.wearer_override {
                Some(id) => {
                    let w = (0..2).find(|&t| tracks.majority_id(t) == Some(id)).ok_or_else(|| {
                        IngestError::seq(
                            name,
                            format!(
                                "--wearer-map gives body id {id}, but the bodies' ids are {:?} and {:?}",
                                tracks.majority_id(0),
                                tracks.majority_id(1)
                            ),
                        )
                    })?;
                    let scores = panoptic::wearer_scores(&tracks, &camera_yaw, &neck_x);
                    (
                        w,
                        WearerChoice {
                            body_id: id,
                            interactee_id: tracks.majority_id(1 - w),
                            rule: "override".into(),
                            score: None,
                            detail: format!(
                                "from --wearer-map; automatic scores {:.3} and {:.3}",
                                scores[0].0, scores[1].0
                            ),
                        },
                    )
                }
                None => panoptic::identify_wearer(name, &tracks, &camera_yaw, &neck_x)?,
            };
            wearer_choice = Some(choice);
            let missing_wearer = tracks.frames.iter().filter(|f| f.body[w].is_none()).count();
            if missing_wearer > 0 {
                warnings.push(format!(
                    "{missing_wearer} frame(s) without the wearer's body (scored as invalid)"
                ));
            }
            panoptic_choice = Some((tracks, w));
        }
    }
    let levels = match (opts.level_kinect, seq.capture) {
        (true, Capture::Kinect) => SequenceLevels {
            wearer: Some(kinect_leveller(&gt_files, n)?),
            interactee: match &interactee_files {
                Some(files) => Some(kinect_leveller(files, n)?),
                None => None,
            },
        },
        _ => SequenceLevels::default(),
    };

    // Frames: size from the header, built-in scene feature, optional pass-through.
    let seq_scene = opts.scene.for_sequence(name, n as usize)?;
    let mut writer = SequenceWriter::create(out_file, seq.capture, RELEASE_FPS)?;
    let mut size: Option<(u32, u32)> = None;
    let mut next_stack = stacks_in_order();
    let mut undefined = 0;
    for k in 1..=n {
        let path = &frame_files.path(k);
        let bytes = text::read_limited(path, 64 << 20)?;
        hasher.add("frames", &format!("imxx{k}.jpg"), &bytes);
        let (w, h) = jpeg::jpeg_size(path, &bytes)?;
        match size {
            None => size = Some((w, h)),
            Some(s) if s != (w, h) => {
                return Err(IngestError::parse(
                    path,
                    format!("frame is {w}x{h}, earlier frames are {}x{}", s.0, s.1),
                ));
            }
            _ => {}
        }
        let scene = seq_scene.of_frame((k - 1) as usize, Some((path, &bytes)), None)?;
        let i = (k - 1) as usize;
        // This frame's people.
        let (wearer, wearer_conf, wearer_id, interactee, interactee_conf, interactee_id) =
            match &panoptic_choice {
                None => {
                    let p = &gt_files.path(k);
                    let gt = hasher.add_file("gt-egopose", p, text::MAX_TEXT_BYTES)?;
                    let wearer = kinect_pose(p, &gt)?;
                    let interactee = match &interactee_files {
                        Some(files) => {
                            let p = &files.path(k);
                            let bytes =
                                hasher.add_file("gt-interactee", p, text::MAX_TEXT_BYTES)?;
                            Some(kinect_pose(p, &bytes)?)
                        }
                        None => None,
                    };
                    (wearer, None, None, interactee, None, None)
                }
                Some((tracks, wt)) => {
                    let bodies = panoptic::read_scene(&gt_files.path(k))?;
                    let picked = tracks.frames[i].body;
                    let take = |t: usize| picked[t].and_then(|b| bodies.get(b));
                    let person = |t: usize| match take(t) {
                        Some(b) => (b.pose.clone(), b.confidence.clone(), Some(b.id)),
                        None => (vec![[f64::NAN; 3]; 19], vec![-1.0; 19], None),
                    };
                    let (wp, wc, wid) = person(*wt);
                    let (ip, ic, iid) = person(1 - *wt);
                    (wp, Some(wc), wid, Some(ip), Some(ic), iid)
                }
            };
        // The release's numbers, as released (Kinect normalised, Panoptic cm y down), turned
        // level with --level-kinect.
        let wearer = levels.wearer(ReleasedPose::new(wearer));
        let interactee = interactee.map(|p| levels.interactee(ReleasedPose::new(p)));
        if you2me_core::frame::BodyFrame::of_pose(seq.capture, &wearer).is_err() {
            undefined += 1;
        }
        let det = match op_file(k) {
            Some(p) => Some(openpose::read(&p)?),
            None => None,
        };
        let keypoints = openpose::keypoints_msg(det.as_ref(), op_scale, k, w, h);
        if let Some(bad) = keypoints.keypoints.chunks_exact(3).find(|c| {
            c[2] > 0.0
                && (c[0] < -0.5 * w as f64
                    || c[0] > 1.5 * w as f64
                    || c[1] < -0.5 * h as f64
                    || c[1] > 1.5 * h as f64)
        }) {
            let p = op_file(k).unwrap_or_default();
            return Err(IngestError::parse(
                p,
                format!(
                    "keypoint ({}, {}) far outside the {w}x{h} frame",
                    bad[0], bad[1]
                ),
            ));
        }
        let (values, source) = next_stack(i)?;
        let hmsg = HomographyMsg {
            frame: k,
            source: source.to_string(),
            values,
        };
        let rec = FrameRecord {
            frame: k,
            wearer_released: &wearer,
            wearer_confidence: wearer_conf.as_deref(),
            wearer_body_id: wearer_id,
            interactee_released: interactee.as_ref(),
            interactee_confidence: interactee_conf.as_deref(),
            interactee_body_id: interactee_id,
            keypoints: &keypoints,
            homography: &hmsg,
            scene: Some((seq_scene.name(), &scene)),
            jpeg: opts.images.then_some(bytes.as_slice()),
        };
        writer.write_frame(&rec)?;
    }
    let (image_width, image_height) = size.unwrap_or((0, 0));
    if undefined > 0 {
        warnings.push(format!(
            "{undefined} frame(s) where the wearer's shoulders give no person-centric frame"
        ));
    }
    let meta = SequenceMeta {
        sequence: name.to_string(),
        capture: seq.capture,
        activity,
        frames: n,
        fps: RELEASE_FPS,
        image_width,
        image_height,
        has_interactee_3d: interactee_files.is_some() || panoptic_choice.is_some(),
        has_images: opts.images,
        homography_layout: layout.to_string(),
        scene_extractor: Some(seq_scene.name().to_string()),
        scene_dim: Some(seq_scene.dim() as u32),
        openpose_scale: op_scale.to_string(),
        wearer: wearer_choice.clone(),
        source_hashes: hasher
            .groups
            .into_iter()
            .map(|(k, v)| (k, hex(&v.finalize())))
            .collect(),
        warnings: warnings.clone(),
        tool_version: you2me_core::TOOL_VERSION.to_string(),
        sync: None,
        levelled: levels.record(),
    };
    writer.finish(&meta)?;
    Ok(ManifestEntry {
        sequence: name.to_string(),
        capture: seq.capture,
        activity,
        frames: n,
        file: String::new(),
        sha256: String::new(),
        input_hash: String::new(),
        wearer: wearer_choice,
        warnings,
        release_name: None,
    })
}

/// The levelling of one stream of Kinect files, frames 1..=n, read once more for it.
fn kinect_leveller(files: &NumberedFiles, n: u32) -> Result<Leveller> {
    let mut fit = RollFit::default();
    for k in 1..=n {
        let p = files.path(k);
        let bytes = text::read_limited(&p, text::MAX_TEXT_BYTES)?;
        fit.add(&ReleasedPose::new(kinect_pose(&p, &bytes)?));
    }
    fit.finish().ok_or_else(|| {
        IngestError::parse(
            files.path(1),
            format!("{} (of frames 1..={n})", crate::level::UNLEVELLABLE),
        )
    })
}

fn kinect_pose(path: &Path, bytes: &[u8]) -> Result<Pose> {
    let text =
        std::str::from_utf8(bytes).map_err(|_| IngestError::parse(path, "not UTF-8 text"))?;
    let mut v = Vec::with_capacity(75);
    for (i, line) in text.lines().enumerate() {
        for tok in line
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|t| !t.is_empty())
        {
            v.push(text::parse_number(tok).ok_or_else(|| {
                IngestError::parse_line(path, i + 1, format!("not a number: {tok:?}"))
            })?);
        }
    }
    if v.len() != 75 {
        return Err(IngestError::parse(
            path,
            format!(
                "expected 75 numbers (25 Kinect joints x 3), found {}",
                v.len()
            ),
        ));
    }
    if v.iter().any(|x| x.abs() > 1e3) {
        return Err(IngestError::parse(
            path,
            "absurd coordinate: released Kinect poses are normalised to about [0, 1]",
        ));
    }
    unflatten(&v).ok_or_else(|| IngestError::parse(path, "bad pose"))
}
