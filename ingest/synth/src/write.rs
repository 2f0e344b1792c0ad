//! The release's file formats, written for one simulated sequence.

use crate::body::Subject;
use crate::camera::stack_135;
use crate::imaging::{self, blur_vector, ExposureDrift, Imaging};
use crate::kinect::{KinectNoise, KinectTrack, KinectTruth, KINECT_FPS};
use crate::motion::{Layout, Posture};
use crate::num::{join_g, join_g_comma};
use crate::openpose::keypoints_json;
use crate::render::{body_prims, draw_prims, encode_jpeg, render_room, to_mat, Prim};
use crate::sim::{kinect_released, KinectSensor, MocapClock, Simulation, FPS};
use crate::{HomographySource, SynthConfig, SynthError};
use nalgebra::Matrix3;
use opencv::core::{self, Mat, Scalar, Size, Vector};
use opencv::prelude::*;
use opencv::{imgcodecs, videoio};
use rayon::prelude::*;
use serde::Serialize;
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use you2me_core::{Activity, Capture};
use you2me_features::homography::{
    grey100_from_jpeg, pairwise_homography, stack_from_pairs, HomographyOptions,
};

/// Panoptic's HD frame rate, used by the unsynchronised `hdPose3d` stream.
const PANOPTIC_HD_FPS: f64 = 29.97;
/// A softball-sized ball (m).
const BALL_RADIUS: f64 = 0.06;
/// The unsynchronised streams run this long past the end of the video.
const TAIL_S: f64 = 2.0;

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> SynthError + '_ {
    move |source| SynthError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn cv_err(path: &Path) -> impl FnOnce(opencv::Error) -> SynthError + '_ {
    move |e| SynthError::OpenCv {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// The temporary name of `path` while it is being written (same directory, so the rename is
/// atomic; a reader never sees a half-written file under the final name).
fn temp_of(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp"))
}

/// Write-to-temp-then-rename. No fsync: a dataset of ~10^4 small files would take minutes to
/// sync, and a crash is recovered by regenerating (the output is deterministic).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), SynthError> {
    let tmp = temp_of(path);
    fs::write(&tmp, bytes).map_err(io_err(path))?;
    fs::rename(&tmp, path).map_err(|e| {
        let _ = fs::remove_file(&tmp);
        SynthError::Io {
            path: path.to_path_buf(),
            source: e,
        }
    })
}

pub fn mkdirs(path: &Path) -> Result<(), SynthError> {
    fs::create_dir_all(path).map_err(io_err(path))
}

/// One Kinect ground-truth line: 75 numbers, 5 significant digits, like MATLAB `dlmwrite`.
pub fn kinect_pose_text(pose: &[[f64; 3]; 25]) -> String {
    let mut s = join_g(pose.iter().flat_map(|p| p.iter().copied()), 5);
    s.push('\n');
    s
}

/// A 3x3 homography as `dlmwrite(' ')` writes it: 3 text rows (row-major reading order).
pub fn h3x3_text(h: &Matrix3<f64>) -> String {
    let mut s = String::new();
    for r in 0..3 {
        s.push_str(&join_g((0..3).map(|c| h[(r, c)]), 5));
        s.push('\n');
    }
    s
}

/// A Panoptic body: its id, its 19 joints in cm and their confidences.
pub type PanopticBody = (i64, [[f64; 3]; 19], [f64; 19]);

/// One Panoptic `body3DScene` JSON: bodies as (id, joints in cm, confidences).
pub fn panoptic_json(univ_ms: f64, bodies: &[PanopticBody]) -> String {
    let mut s = format!(
        "{{\"version\":0.7,\"univTime\":{univ_ms:.3},\"fpsType\":\"hd_29_97\",\"bodies\":["
    );
    for (i, (id, joints, conf)) in bodies.iter().enumerate() {
        if i > 0 {
            s.push(',');
        }
        s.push_str(&format!("{{\"id\":{id},\"joints19\":["));
        let vals = joints
            .iter()
            .zip(conf.iter())
            .flat_map(|(p, c)| [p[0], p[1], p[2], *c]);
        s.push_str(&join_g_comma(vals, 6));
        s.push_str("]}");
    }
    s.push_str("]}\n");
    s
}

#[derive(Debug, Clone, Serialize)]
pub struct PanopticTruth {
    pub wearer_body_id: i64,
    pub interactee_body_id: i64,
    /// Position of the wearer in every frame's `bodies` list.
    pub wearer_list_index: usize,
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct OpenPoseTruth {
    pub frames_with_interactee: u64,
    /// Interactee in view but the frame has `people: []`.
    pub dropped_frames: u64,
    pub spurious_frames: u64,
    /// Frames whose interactee detection has left and right exchanged.
    pub swapped_frames: u64,
    /// Frames where the interactee was out of view or behind the camera.
    pub out_of_view_frames: u64,
    pub visible_keypoints: u64,
    pub missed_keypoints: u64,
    pub realised_miss_rate: f64,
}

/// What the camera's imaging did to one sequence's frames.
#[derive(Debug, Clone, Serialize)]
pub struct ImagingTruth {
    pub exposure_gain_min: f64,
    pub exposure_gain_max: f64,
    /// Length of the motion blur, pixels of the full frame: median and 95th percentile over
    /// the frames.
    pub blur_px_median: f64,
    pub blur_px_p95: f64,
}

impl ImagingTruth {
    fn of(sim: &Simulation, imager: &Imager) -> ImagingTruth {
        let gains: Vec<f64> = sim.frames.iter().map(|f| imager.drift.gain(f.t)).collect();
        let mut blur: Vec<f64> = (0..sim.frames.len())
            .map(|n| {
                let b = imager.blur(sim, n);
                b[0].hypot(b[1])
            })
            .collect();
        blur.sort_by(f64::total_cmp);
        let at = |q: f64| blur[((blur.len() - 1) as f64 * q).round() as usize];
        ImagingTruth {
            exposure_gain_min: gains.iter().copied().fold(f64::INFINITY, f64::min),
            exposure_gain_max: gains.iter().copied().fold(0.0, f64::max),
            blur_px_median: at(0.5),
            blur_px_p95: at(0.95),
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct UnprocessedTruth {
    pub video: String,
    /// Video frame size; odd frame sides are padded by one replicated pixel (H.264 4:2:0).
    pub video_size: [u32; 2],
    /// Wearer (`kinect_skeleton.csv`) and interactee streams, or the Panoptic folder.
    pub skeleton: Vec<String>,
    /// Samples in the skeleton stream(s).
    pub samples: u64,
    /// Nominal sample rate on the mocap clock.
    pub nominal_rate_hz: f64,
    /// The same rate measured on the video clock: nominal * (1 + eps).
    pub rate_on_video_clock_hz: f64,
}

/// The truth about one sequence, for `synth.json`.
#[derive(Debug, Clone, Serialize)]
pub struct SeqTruth {
    pub capture: Capture,
    pub name: String,
    pub activity: Activity,
    pub seed: u64,
    /// The recording session ([`crate::SynthConfig::sequences_per_session`]), when sessions
    /// hold several sequences.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub session: Option<String>,
    pub frames: usize,
    pub coupling: f64,
    pub layout: Layout,
    pub wearer: Subject,
    pub interactee: Subject,
    /// Own posture schedules [wearer, interactee] overlapping the video: (start s, posture).
    pub postures: [Vec<(f64, Posture)>; 2],
    /// Weight w of the interactee's posture in the wearer's (hand games: pat-a-cake partners
    /// sit or stand together): wearer leg/trunk parameters = (1 - w) own + w interactee's.
    /// 0 for the other activities.
    pub wearer_posture_follows_interactee: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub panoptic: Option<PanopticTruth>,
    /// The Kinects of [wearer, interactee].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kinect_sensors: Option<[KinectSensor; 2]>,
    /// What the Kinect tracker did at the synchronised frames.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kinect_tracking: Option<KinectTruth>,
    pub openpose: OpenPoseTruth,
    pub imaging: ImagingTruth,
    /// Mapping between video time and the mocap clock (Panoptic `univTime` uses it too).
    pub mocap_clock: MocapClock,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unprocessed: Option<UnprocessedTruth>,
}

/// Progress shared by all sequences.
pub struct Progress<'a> {
    pub done: AtomicU64,
    pub total: u64,
    pub report: &'a (dyn Fn(u64, u64) + Sync),
}

impl Progress<'_> {
    fn tick(&self) {
        let d = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        (self.report)(d, self.total);
    }
}

fn panoptic_bodies(
    sim: &Simulation,
    w: &crate::body::Body,
    i: &crate::body::Body,
    conf: &[[f64; 19]; 2],
) -> Vec<(i64, [[f64; 3]; 19], [f64; 19])> {
    let spec = &sim.spec;
    let wb = (spec.wearer_id, Simulation::panoptic_cm(w), conf[0]);
    let ib = (1 - spec.wearer_id, Simulation::panoptic_cm(i), conf[1]);
    if spec.wearer_first {
        vec![wb, ib]
    } else {
        vec![ib, wb]
    }
}

/// The camera's imaging of one sequence.
struct Imager {
    imaging: Imaging,
    drift: ExposureDrift,
}

impl Imager {
    /// The motion blur of frame `n` (0-based): none on the first.
    fn blur(&self, sim: &Simulation, n: usize) -> [f64; 2] {
        match n.checked_sub(1) {
            Some(p) => blur_vector(
                &sim.intr,
                &sim.frames[p].cam,
                &sim.frames[n].cam,
                self.imaging.shutter,
            ),
            None => [0.0, 0.0],
        }
    }
}

/// Render frame `n` (0-based) to JPEG bytes.
fn render_frame(
    sim: &Simulation,
    n: usize,
    imager: &Imager,
    path: &Path,
) -> Result<Vec<u8>, SynthError> {
    let f = &sim.frames[n];
    let bg = render_room(&sim.room, &f.cam, &sim.intr, n as u32 + 1);
    let mut mat = to_mat(&bg, &sim.intr).map_err(cv_err(path))?;
    let mut prims = Vec::with_capacity(40);
    body_prims(&f.interactee, &sim.looks[1], false, &mut prims);
    body_prims(&f.wearer, &sim.looks[0], true, &mut prims);
    if let Some(b) = f.ball {
        prims.push(Prim::Blob {
            c: b,
            r: BALL_RADIUS,
            col: [30.0, 120.0, 240.0],
        });
    }
    draw_prims(&mut mat, &prims, &f.cam, &sim.intr).map_err(cv_err(path))?;
    let shot =
        imaging::apply(&mat, imager.drift.gain(f.t), imager.blur(sim, n)).map_err(cv_err(path))?;
    encode_jpeg(&shot).map_err(cv_err(path))
}

/// The folders of one sequence's release files.
struct Dirs {
    frames: PathBuf,
    homography: PathBuf,
    openpose: PathBuf,
    ego: PathBuf,
    interactee: PathBuf,
    skeletons: PathBuf,
}

/// Render and write frame `n` (0-based) and its per-frame files (all but the homography);
/// returns the extractor's grey image of the frame when the homographies are extracted.
fn write_frame(
    sim: &Simulation,
    n: usize,
    source: HomographySource,
    dirs: &Dirs,
    imager: &Imager,
    kinect: Option<&KinectTrack>,
    progress: &Progress<'_>,
) -> Result<Option<Mat>, SynthError> {
    let big_n = n + 1;
    let f = &sim.frames[n];
    let jpg_path = dirs.frames.join(format!("imxx{big_n}.jpg"));
    let jpg = render_frame(sim, n, imager, &jpg_path)?;
    write_atomic(&jpg_path, &jpg)?;
    write_atomic(
        &dirs.openpose.join(format!("imxx{big_n}_keypoints.json")),
        keypoints_json(&f.det).as_bytes(),
    )?;
    // a Kinect sequence's ground truth is its sensor's stream, a Panoptic one's the dome's
    match kinect {
        Some(track) => {
            let [w, i] = track.at_video(&sim.clock, f.t).map(|p| kinect_released(&p));
            write_atomic(
                &dirs.ego.join(format!("p{big_n}.txt")),
                kinect_pose_text(&w).as_bytes(),
            )?;
            write_atomic(
                &dirs.interactee.join(format!("pose2_{big_n}.txt")),
                kinect_pose_text(&i).as_bytes(),
            )?;
        }
        None => {
            let univ = sim.clock.univ_zero_ms + 1000.0 * sim.clock.mocap_s(f.t);
            let bodies = panoptic_bodies(sim, &f.wearer, &f.interactee, &f.conf);
            write_atomic(
                &dirs.skeletons.join(format!("body3DScene_{big_n}.json")),
                panoptic_json(univ, &bodies).as_bytes(),
            )?;
        }
    }
    progress.tick();
    match source {
        HomographySource::Extracted => {
            grey100_from_jpeg(&jpg)
                .map(Some)
                .map_err(|e| SynthError::OpenCv {
                    path: jpg_path.clone(),
                    message: format!("homography extractor: {e}"),
                })
        }
        HomographySource::Exact => Ok(None),
    }
}

/// The end of the unsynchronised streams on the video clock.
fn stream_end_s(sim: &Simulation) -> f64 {
    (sim.frames.len().max(1) - 1) as f64 / FPS + TAIL_S
}

/// The Kinect's measurement of the sequence, over the video and the streams' tail.
fn kinect_track(sim: &Simulation, noise: &KinectNoise) -> KinectTrack {
    KinectTrack::measure(sim, noise, sim.clock.mocap_s(stream_end_s(sim)))
}

/// Write all files of one sequence under `out`.
pub fn write_sequence(
    out: &Path,
    sim: &Simulation,
    cfg: &SynthConfig,
    progress: &Progress<'_>,
) -> Result<SeqTruth, SynthError> {
    let source = cfg.homography;
    let imager = Imager {
        imaging: cfg.imaging,
        drift: ExposureDrift::new(sim.spec.seed, &cfg.imaging),
    };
    // the Kinect's stream, for a Kinect sequence only
    let track = (sim.spec.capture == Capture::Kinect).then(|| kinect_track(sim, &cfg.kinect));
    let spec = &sim.spec;
    let seq_dir = out.join(spec.capture.release_dir()).join(&spec.name);
    let sync = seq_dir.join("synchronized");
    let frames_dir = sync.join("frames");
    let hom_dir = seq_dir.join("features").join("homography");
    let op_dir = seq_dir
        .join("features")
        .join("openpose")
        .join("output_json");
    let (ego_dir, int_dir, skel_dir) = (
        sync.join("gt-egopose"),
        sync.join("gt-interactee"),
        sync.join("gt-skeletons"),
    );
    for d in [&frames_dir, &hom_dir, &op_dir] {
        mkdirs(d)?;
    }
    match spec.capture {
        Capture::Kinect => {
            mkdirs(&ego_dir)?;
            mkdirs(&int_dir)?;
        }
        Capture::Panoptic => mkdirs(&skel_dir)?,
    }
    let dirs = Dirs {
        frames: frames_dir,
        homography: hom_dir,
        openpose: op_dir,
        ego: ego_dir,
        interactee: int_dir,
        skeletons: skel_dir,
    };

    // Frames in chunks, so that the extractor's grey images of one chunk only are held.
    const CHUNK: usize = 256;
    let n_frames = sim.frames.len();
    let mut extracted: Vec<[f64; 9]> = Vec::new();
    let mut last_grey: Option<Mat> = None;
    for start in (0..n_frames).step_by(CHUNK) {
        let end = (start + CHUNK).min(n_frames);
        let greys: Vec<Option<Mat>> = (start..end)
            .into_par_iter()
            .map(|n| write_frame(sim, n, source, &dirs, &imager, track.as_ref(), progress))
            .collect::<Result<_, _>>()?;
        if source == HomographySource::Extracted {
            let greys: Vec<Mat> = last_grey
                .take()
                .into_iter()
                .chain(greys.into_iter().flatten())
                .collect();
            let pairs: Vec<[f64; 9]> = (1..greys.len())
                .into_par_iter()
                .map(|i| {
                    pairwise_homography(&greys[i - 1], &greys[i], &HomographyOptions::default())
                })
                .collect::<Result<_, _>>()
                .map_err(|e| SynthError::OpenCv {
                    path: dirs.frames.clone(),
                    message: format!("homography extractor: {e}"),
                })?;
            extracted.extend(pairs);
            last_grey = greys.into_iter().last();
        }
    }
    // The homography files: frame N's holds the motions up to N-1 -> N.
    (2..=n_frames)
        .into_par_iter()
        .try_for_each(|big_n| -> Result<(), SynthError> {
            let path = dirs.homography.join(format!("h{}.txt", big_n - 2));
            let text = match (spec.capture, source) {
                (Capture::Kinect, HomographySource::Extracted) => {
                    join_g(stack_from_pairs(&extracted, big_n), 5) + "\n"
                }
                (Capture::Kinect, HomographySource::Exact) => {
                    join_g(stack_135(&sim.pairs, big_n), 5) + "\n"
                }
                (Capture::Panoptic, HomographySource::Extracted) => {
                    h3x3_text(&Matrix3::from_row_slice(&extracted[big_n - 2]))
                }
                (Capture::Panoptic, HomographySource::Exact) => h3x3_text(&sim.pairs[big_n - 2]),
            };
            write_atomic(&path, text.as_bytes())
        })?;

    let mut op = OpenPoseTruth::default();
    for f in &sim.frames {
        let d = &f.det;
        if d.interactee.is_some() {
            op.frames_with_interactee += 1;
        }
        if d.dropped {
            op.dropped_frames += 1;
        }
        if d.spurious {
            op.spurious_frames += 1;
        }
        if d.swapped && d.interactee.is_some() {
            op.swapped_frames += 1;
        }
        if d.visible == 0 {
            op.out_of_view_frames += 1;
        }
        if d.interactee.is_some() {
            op.visible_keypoints += d.visible as u64;
            op.missed_keypoints += d.missed as u64;
        }
    }
    op.realised_miss_rate = if op.visible_keypoints > 0 {
        op.missed_keypoints as f64 / op.visible_keypoints as f64
    } else {
        0.0
    };

    let dur = sim.frames.len() as f64 / FPS;
    let clip = |v: &Vec<(f64, Posture)>| -> Vec<(f64, Posture)> {
        // segments overlapping [0, dur): the one in force at 0 and those starting later
        let first = v.partition_point(|s| s.0 <= 0.0).saturating_sub(1);
        v[first..].iter().filter(|s| s.0 < dur).copied().collect()
    };
    let sc = &sim.scenario;
    Ok(SeqTruth {
        capture: spec.capture,
        name: spec.name.clone(),
        activity: spec.activity,
        seed: spec.seed,
        session: spec.session.clone(),
        frames: sim.frames.len(),
        coupling: sc.coupling,
        layout: sc.layout.clone(),
        wearer: sc.wearer.clone(),
        interactee: sc.interactee.clone(),
        postures: [clip(&sc.postures[0]), clip(&sc.postures[1])],
        wearer_posture_follows_interactee: if spec.activity == Activity::HandGames {
            sc.coupling
        } else {
            0.0
        },
        panoptic: (spec.capture == Capture::Panoptic).then(|| PanopticTruth {
            wearer_body_id: spec.wearer_id,
            interactee_body_id: 1 - spec.wearer_id,
            wearer_list_index: if spec.wearer_first { 0 } else { 1 },
        }),
        kinect_sensors: (spec.capture == Capture::Kinect).then_some(sim.kinect),
        kinect_tracking: track
            .as_ref()
            .map(|k| k.truth(&sim.clock, sim.frames.iter().map(|f| f.t))),
        openpose: op,
        imaging: ImagingTruth::of(sim, &imager),
        mocap_clock: sim.clock,
        unprocessed: None,
    })
}

/// While alive, memory handed out by glibc's malloc is filled with a fixed byte pattern
/// (`mallopt(M_PERTURB)`; elsewhere a no-op).
///
/// The OpenCV 4.6 / FFmpeg / x264 encode path reads some heap memory it never wrote (the
/// video differed from run to run with identical input frames, and became byte-identical
/// under `MALLOC_PERTURB_`), so its output depended on what earlier, multi-threaded work left
/// in the heap. A fixed fill makes those bytes, and the video, reproducible. The setting is
/// process-wide, so it is held only while the encoder runs and then switched off again.
struct FixedMallocFill;

impl FixedMallocFill {
    fn on() -> FixedMallocFill {
        #[cfg(all(target_os = "linux", target_env = "gnu"))]
        // SAFETY: mallopt only changes glibc's fill byte for later malloc/free calls.
        unsafe {
            libc::mallopt(libc::M_PERTURB, 0xA5);
        }
        FixedMallocFill
    }
}

impl Drop for FixedMallocFill {
    fn drop(&mut self) {
        #[cfg(all(target_os = "linux", target_env = "gnu"))]
        // SAFETY: as above; 0 restores glibc's default (no fill).
        unsafe {
            libc::mallopt(libc::M_PERTURB, 0);
        }
    }
}

/// The unsynchronised part: the ego video (from the JPEGs already written) and the skeleton
/// stream(s) on the mocap clock.
pub fn write_unprocessed(
    out: &Path,
    sim: &Simulation,
    kinect: &KinectNoise,
    progress: &Progress<'_>,
) -> Result<UnprocessedTruth, SynthError> {
    let seq_dir = out
        .join(sim.spec.capture.release_dir())
        .join(&sim.spec.name);
    let frames_dir = seq_dir.join("synchronized").join("frames");
    let dir = seq_dir.join("unprocessed");
    mkdirs(&dir)?;
    let video = dir.join("ego.mp4");
    // the container is chosen from the extension, so the temporary name keeps ".mp4"
    let tmp = dir.join(".ego.tmp.mp4");
    // H.264 in 4:2:0 needs even sides: an odd frame (227) is padded by one replicated
    // column/row at the right/bottom, so the top-left W x H of the video is the frame.
    let (pad_x, pad_y) = ((sim.intr.width % 2) as i32, (sim.intr.height % 2) as i32);
    {
        let size = Size::new(
            sim.intr.width as i32 + pad_x,
            sim.intr.height as i32 + pad_y,
        );
        let fourcc = videoio::VideoWriter::fourcc('a', 'v', 'c', '1').map_err(cv_err(&video))?;
        let _fill = FixedMallocFill::on();
        let mut writer = videoio::VideoWriter::new_with_backend(
            &tmp,
            videoio::CAP_FFMPEG,
            fourcc,
            FPS,
            size,
            true,
        )
        .map_err(cv_err(&video))?;
        if !writer.is_opened().map_err(cv_err(&video))? {
            return Err(SynthError::OpenCv {
                path: video.clone(),
                message: "VideoWriter (FFmpeg, avc1) did not open".into(),
            });
        }
        for n in 1..=sim.frames.len() {
            let jpg_path = frames_dir.join(format!("imxx{n}.jpg"));
            let bytes = fs::read(&jpg_path).map_err(io_err(&jpg_path))?;
            let img =
                imgcodecs::imdecode(&Vector::<u8>::from_slice(&bytes), imgcodecs::IMREAD_COLOR)
                    .map_err(cv_err(&jpg_path))?;
            let mut padded = Mat::default();
            core::copy_make_border(
                &img,
                &mut padded,
                0,
                pad_y,
                0,
                pad_x,
                core::BORDER_REPLICATE,
                Scalar::default(),
            )
            .map_err(cv_err(&jpg_path))?;
            writer.write(&padded).map_err(cv_err(&video))?;
            progress.tick();
        }
        writer.release().map_err(cv_err(&video))?;
    }
    fs::rename(&tmp, &video).map_err(io_err(&video))?;

    // OpenPose run on the video, named the way OpenPose names per-frame output of a video
    // (`<video>_<frame, 12 digits, 0-based>_keypoints.json`). The video is frame-identical to
    // the synchronised JPEGs, so the detections are those of the synchronised folder.
    let op_dir = dir.join("openpose");
    mkdirs(&op_dir)?;
    let op_src = seq_dir
        .join("features")
        .join("openpose")
        .join("output_json");
    for n in 1..=sim.frames.len() {
        let src = op_src.join(format!("imxx{n}_keypoints.json"));
        let bytes = fs::read(&src).map_err(io_err(&src))?;
        write_atomic(
            &op_dir.join(format!("ego_{:012}_keypoints.json", n - 1)),
            &bytes,
        )?;
    }

    let video_size = [
        sim.intr.width + pad_x as u32,
        sim.intr.height + pad_y as u32,
    ];
    let t_end = stream_end_s(sim);
    let mut rng = crate::sim::stream(sim.spec.seed, 6);
    match sim.spec.capture {
        Capture::Kinect => {
            let track = kinect_track(sim, kinect);
            let mut header = String::from("timestamp_s");
            for j in 0..25 {
                header.push_str(&format!(",joint{j}_x,joint{j}_y,joint{j}_z"));
            }
            header.push('\n');
            let (mut w_csv, mut i_csv) = (header.clone(), header);
            let mut k = 0u64;
            loop {
                let tau = k as f64 / KINECT_FPS;
                let t = sim.clock.video_s(tau);
                if t > t_end {
                    break;
                }
                let [w, i] = track.frame(k as usize);
                for (csv, b) in [(&mut w_csv, &w), (&mut i_csv, &i)] {
                    csv.push_str(&format!("{tau:.6}"));
                    for p in b {
                        csv.push_str(&format!(",{:.6},{:.6},{:.6}", p[0], p[1], p[2]));
                    }
                    csv.push('\n');
                }
                k += 1;
            }
            write_atomic(&dir.join("kinect_skeleton.csv"), w_csv.as_bytes())?;
            write_atomic(
                &dir.join("kinect_skeleton_interactee.csv"),
                i_csv.as_bytes(),
            )?;
            Ok(UnprocessedTruth {
                video: "unprocessed/ego.mp4".into(),
                video_size,
                skeleton: vec![
                    "unprocessed/kinect_skeleton.csv".into(),
                    "unprocessed/kinect_skeleton_interactee.csv".into(),
                ],
                samples: k,
                nominal_rate_hz: KINECT_FPS,
                rate_on_video_clock_hz: KINECT_FPS * (1.0 + sim.clock.eps),
            })
        }
        Capture::Panoptic => {
            let hd = dir.join("hdPose3d");
            mkdirs(&hd)?;
            let mut k = 0u64;
            loop {
                let tau = k as f64 / PANOPTIC_HD_FPS;
                let t = sim.clock.video_s(tau);
                if t > t_end {
                    break;
                }
                let (w, i) = sim.bodies_at(t);
                let conf = sim.draw_conf(&mut rng);
                let univ = sim.clock.univ_zero_ms + 1000.0 * tau;
                let bodies = panoptic_bodies(sim, &w, &i, &conf);
                write_atomic(
                    &hd.join(format!("body3DScene_{k}.json")),
                    panoptic_json(univ, &bodies).as_bytes(),
                )?;
                k += 1;
            }
            Ok(UnprocessedTruth {
                video: "unprocessed/ego.mp4".into(),
                video_size,
                skeleton: vec!["unprocessed/hdPose3d".into()],
                samples: k,
                nominal_rate_hz: PANOPTIC_HD_FPS,
                rate_on_video_clock_hz: PANOPTIC_HD_FPS * (1.0 + sim.clock.eps),
            })
        }
    }
}
