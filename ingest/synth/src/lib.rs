//! Synthetic You2Me data in exactly the public release layout.
//!
//! Nobody on the project has the real tarballs, so the ingest path is exercised end to end on
//! data generated here: two people (a chest-camera wearer and an interactee) doing the four
//! You2Me activities, rendered from the wearer's chest camera, with ground truth written the
//! way the release writes it (Kinect: normalised 25-joint text files; CMU Panoptic: `joints19`
//! JSON in centimetres with y down), OpenPose-like detections with realistic failures,
//! homography features computed from the rendered frames (or exact), and optionally the unsynchronised
//! "unprocessed" streams. Because the generator knows the truth (`synth.json`: who the CMU
//! wearer is, the coupling between the two people, clock offsets), tests can check that
//! ingest and methods recover it.
//!
//! The generative model and all conventions are described in `README.md` next to this crate.
//! Output is byte-identical for the same seed and configuration.
//!
//! It must never depend on `you2me-ingest`: it writes the release that ingest reads, and a
//! shared bug would hide on both sides.

mod body;
pub mod calibration;
pub mod camera;
mod furniture;
mod imaging;
mod kinect;
mod motion;
mod num;
mod openpose;
mod render;
mod sim;
mod write;

pub use imaging::Imaging;
pub use kinect::KinectNoise;

/// The generator's revision: bumped whenever one seed and configuration give other files, so
/// that a cached synthetic data set (`experiment`) is regenerated rather than reused.
/// 2: the camera's exposure drift and motion blur, OpenPose left/right swaps.
/// 3: the Kinect ground truth is a tracker's measurement (jitter, inferred joints, backs
/// taken for fronts), sampled on the sensor's clock and resampled at the video frames.
/// 4: OpenPose's keypoint noise per joint and relative to the person's size in the image;
/// furniture along the walls.
pub const REVISION: u32 = 4;
pub use openpose::DetectorNoise;

use serde::Serialize;
use sim::{SeqSpec, Simulation};
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicU64;
use you2me_core::{Activity, Capture};

use rayon::prelude::*;

/// What to generate.
#[derive(Debug, Clone, Serialize)]
pub struct SynthConfig {
    pub seed: u64,
    pub captures: Vec<Capture>,
    pub sequences_per_activity: usize,
    /// Frames per sequence (30 fps).
    pub frames: usize,
    /// 0..=1: how strongly the wearer's motion responds to the interactee's (0 = independent).
    pub coupling: f64,
    /// Also write `unprocessed/` (ego video and unsynchronised skeleton streams).
    pub unprocessed: bool,
    /// Side of the square ego frames, pixels.
    pub image_size: u32,
    /// Where the release's homography files come from.
    pub homography: HomographySource,
    /// The chest camera's exposure drift and motion blur.
    pub imaging: Imaging,
    /// The Kinect tracker's errors in the Kinect ground truth.
    pub kinect: KinectNoise,
    /// Whether people sit. `false` is a control: every sitting stretch of the schedule becomes
    /// standing, all else (the schedule's times, every other draw) unchanged. Left out of
    /// `synth.json` when true, so the default's files do not change.
    #[serde(skip_serializing_if = "is_true")]
    pub sitting: bool,
    /// How far each Kinect is rolled about its optical axis, degrees: every sensor of a
    /// sequence is turned by a magnitude drawn uniformly from half this value to this value,
    /// of random sign, so the ground truth's up is not the floor's normal (0 = level sensors;
    /// [`KINECT_ROLL_DEFAULT_DEG`] by default). Left out of `synth.json` when 0, so that a
    /// data set generated with level sensors keeps the bytes it had before sensors rolled.
    #[serde(skip_serializing_if = "is_zero")]
    pub kinect_roll_deg: f64,
    /// Consecutive sequences of one activity recorded in one session: they share the room,
    /// the people's clothes and the Kinects' roll, as the release's numbered runs of a
    /// session do (1 = every sequence its own session). Left out of `synth.json` when 1.
    #[serde(skip_serializing_if = "is_one")]
    pub sequences_per_session: usize,
}

fn is_true(b: &bool) -> bool {
    *b
}

pub(crate) fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

/// The largest `kinect_roll_deg` accepted (the release's sessions lean by 15 deg at most).
pub const KINECT_ROLL_MAX_DEG: f64 = 45.0;

/// The default `kinect_roll_deg`: sensors rolled by 7-14 deg, as the release's Kinect
/// sessions lean in its person-centric frame (the hip, ankle and shoulder lines rolled
/// together, so the frame and not a posture; `README.md`, "Kinect sensor roll"). The default
/// world has the release's difficulties; 0 is the level-sensor control.
pub const KINECT_ROLL_DEFAULT_DEG: f64 = 14.0;

fn is_one(n: &usize) -> bool {
    *n == 1
}

/// Where the synthetic release's homography files come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum HomographySource {
    /// The project's extractor (`you2me_features::homography`: DIS flow on the 100x100 grid,
    /// robust DLT) run on the rendered frames, as the release's were computed from its video:
    /// the camera's translation over the 3D room (the floor, walls and furniture at their
    /// depths) shows as parallax, the people in view and the JPEG blocks as noise.
    #[default]
    Extracted,
    /// The infinite homography of the true camera rotation: no parallax, no noise.
    Exact,
}

impl HomographySource {
    pub const ALL: [HomographySource; 2] = [HomographySource::Extracted, HomographySource::Exact];
    pub fn name(self) -> &'static str {
        match self {
            HomographySource::Extracted => "extracted",
            HomographySource::Exact => "exact",
        }
    }
    pub fn parse(s: &str) -> Option<HomographySource> {
        HomographySource::ALL.into_iter().find(|h| h.name() == s)
    }
}

impl Default for SynthConfig {
    fn default() -> Self {
        SynthConfig {
            seed: 7,
            captures: Capture::ALL.to_vec(),
            sequences_per_activity: 1,
            frames: 360,
            coupling: 1.0,
            unprocessed: false,
            image_size: 227,
            homography: HomographySource::Extracted,
            imaging: Imaging::default(),
            kinect: KinectNoise::default(),
            sitting: true,
            kinect_roll_deg: KINECT_ROLL_DEFAULT_DEG,
            sequences_per_session: 1,
        }
    }
}

/// What was generated.
#[derive(Debug, Clone)]
pub struct SynthSummary {
    pub sequences: Vec<(Capture, String)>,
    pub frames_written: u64,
}

#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: OpenCV: {message}")]
    OpenCv { path: PathBuf, message: String },
    #[error("{path}: cannot serialise JSON: {source}")]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    #[error("{path}: invalid configuration: {message}")]
    Config { path: PathBuf, message: String },
    #[error("{path}: already holds a release folder that this generator did not write (no synth.json); refusing to overwrite")]
    NotOurs { path: PathBuf },
}

/// The truth file's name at the top of the output.
pub const TRUTH_FILE: &str = "synth.json";

/// Kinect sequence numbers per activity, in the style of the real release (the first of each
/// list is what one sequence per activity gets).
fn kinect_numbers(activity: Activity) -> &'static [u32] {
    match activity {
        Activity::Conversation => &[43, 46, 47, 53, 54, 59],
        Activity::HandGames => &[31, 26, 27, 28, 30, 32, 34, 35, 1, 2, 5],
        Activity::ThrowCatch => &[41, 36, 37, 39, 40, 42, 55],
        Activity::Sports => &[57, 56, 58],
    }
}

fn kinect_token(activity: Activity) -> &'static str {
    match activity {
        Activity::Conversation => "convo",
        Activity::HandGames => "patty",
        Activity::ThrowCatch => "catch",
        Activity::Sports => "sport",
    }
}

/// The sequences of one capture: (name, activity).
fn sequence_names(capture: Capture, per_activity: usize) -> Vec<(String, Activity)> {
    let mut out = Vec::new();
    match capture {
        Capture::Kinect => {
            for (a_idx, act) in Activity::ALL.into_iter().enumerate() {
                let nums = kinect_numbers(act);
                for j in 0..per_activity {
                    // beyond the real numbers: 60 + 4 j + activity, unique across activities
                    let n = nums
                        .get(j)
                        .copied()
                        .unwrap_or_else(|| 60 + 4 * (j - nums.len()) as u32 + a_idx as u32);
                    out.push((format!("{}{n}", kinect_token(act)), act));
                }
            }
        }
        Capture::Panoptic => {
            // the CMU release numbers sequences globally, activities in alphabetical order
            let order = [
                ("catch", Activity::ThrowCatch),
                ("convo", Activity::Conversation),
                ("hand", Activity::HandGames),
                ("sports", Activity::Sports),
            ];
            let mut g = 1;
            for (tok, act) in order {
                for i in 1..=per_activity {
                    out.push((format!("{g}-{tok}{i}"), act));
                    g += 1;
                }
            }
        }
    }
    out
}

fn specs(cfg: &SynthConfig) -> Vec<SeqSpec> {
    let mut out = Vec::new();
    let bits = num::mix64(cfg.seed ^ 0x00C0_FFEE);
    let per_session = cfg.sequences_per_session.max(1);
    let mut captures = cfg.captures.clone();
    // each capture once, in the fixed order of Capture::ALL
    captures.sort();
    captures.dedup();
    for capture in captures {
        let code: u64 = match capture {
            Capture::Kinect => 1,
            Capture::Panoptic => 2,
        };
        let seed_of = |i: usize| num::mix64(cfg.seed ^ num::mix64((code << 32) | i as u64));
        let names = sequence_names(capture, cfg.sequences_per_activity);
        for (index, (name, activity)) in names.iter().cloned().enumerate() {
            let seed = seed_of(index);
            // a session: `per_session` consecutive sequences of the activity (sequence_names
            // lists each activity's sequences together), named after its first
            let in_activity = index % cfg.sequences_per_activity;
            let first = index - in_activity % per_session;
            let session = (per_session > 1).then(|| names[first].0.clone());
            // Wearer id and list order cycle through all four combinations (offset by the
            // seed), so consecutive sequences differ and a fixed rule cannot work.
            let i = index as u64;
            let wearer_id = ((i ^ bits) & 1) as i64;
            let wearer_first = (((i >> 1) ^ (bits >> 1)) & 1) == 0;
            out.push(SeqSpec {
                capture,
                name,
                activity,
                seed,
                wearer_id,
                wearer_first,
                sitting: cfg.sitting,
                kinect_roll_deg: cfg.kinect_roll_deg,
                session_seed: seed_of(first),
                session,
            });
        }
    }
    out
}

fn validate(out: &Path, cfg: &SynthConfig) -> Result<(), SynthError> {
    let bad = |m: &str| {
        Err(SynthError::Config {
            path: out.to_path_buf(),
            message: m.to_string(),
        })
    };
    if cfg.frames == 0 {
        return bad("frames must be at least 1");
    }
    if cfg.frames > 1_000_000 {
        return bad("frames must be at most 1000000");
    }
    if !(cfg.coupling.is_finite() && (0.0..=1.0).contains(&cfg.coupling)) {
        return bad("coupling must be within 0..=1");
    }
    if !(32..=4096).contains(&cfg.image_size) {
        return bad("image_size must be within 32..=4096");
    }
    if cfg.sequences_per_activity > 1000 {
        return bad("sequences_per_activity must be at most 1000");
    }
    if !cfg.imaging.is_valid() {
        return bad("imaging: exposure_sd and shutter must be within 0..=1");
    }
    if !(0.0..=KINECT_ROLL_MAX_DEG).contains(&cfg.kinect_roll_deg) {
        return bad(&format!(
            "kinect_roll_deg must be within 0..={KINECT_ROLL_MAX_DEG}"
        ));
    }
    if cfg.sequences_per_session == 0 {
        return bad("sequences_per_session must be at least 1");
    }
    if !cfg.kinect.is_valid() {
        return bad("kinect: jitter_m and inferred_sd_m must be within 0..=0.5 m");
    }
    Ok(())
}

/// Make `out` ready: a previous synthetic output (it has `synth.json`) is replaced; a folder
/// holding `kinect/` or `cmu/` without `synth.json` (perhaps the real release) is refused.
fn prepare_out(out: &Path) -> Result<(), SynthError> {
    if out.exists() && !out.is_dir() {
        return Err(SynthError::Config {
            path: out.to_path_buf(),
            message: "not a directory".into(),
        });
    }
    let truth = out.join(TRUTH_FILE);
    let ours = truth.is_file();
    for c in Capture::ALL {
        let d = out.join(c.release_dir());
        if d.exists() {
            if !ours {
                return Err(SynthError::NotOurs { path: d });
            }
            fs::remove_dir_all(&d).map_err(|e| SynthError::Io {
                path: d.clone(),
                source: e,
            })?;
        }
    }
    if ours {
        fs::remove_file(&truth).map_err(|e| SynthError::Io {
            path: truth.clone(),
            source: e,
        })?;
    }
    write::mkdirs(out)
}

#[derive(Serialize)]
struct CameraTruth {
    model: &'static str,
    hfov_deg: f64,
    intrinsics: camera::Intrinsics,
    feature_intrinsics_100: camera::Intrinsics,
    pixel_convention: &'static str,
    homography: &'static str,
}

#[derive(Serialize)]
struct Truth<'a> {
    generator: &'static str,
    version: &'static str,
    revision: u32,
    seed: u64,
    config: &'a SynthConfig,
    detector_noise: &'a DetectorNoise,
    camera: CameraTruth,
    conventions: [&'static str; 5],
    sequences: Vec<write::SeqTruth>,
}

/// Generate the dataset into `out` with the default detector noise.
pub fn generate(
    out: &Path,
    cfg: &SynthConfig,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<SynthSummary, SynthError> {
    generate_with_noise(out, cfg, &DetectorNoise::default(), progress)
}

/// [`generate`] with an explicit OpenPose noise model.
pub fn generate_with_noise(
    out: &Path,
    cfg: &SynthConfig,
    noise: &DetectorNoise,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<SynthSummary, SynthError> {
    validate(out, cfg)?;
    let rates = [
        noise.miss_rate,
        noise.drop_rate,
        noise.spurious_rate,
        noise.swap_rate,
    ];
    let rates_ok = rates
        .iter()
        .all(|r| r.is_finite() && (0.0..=1.0).contains(r));
    let sigma_ok = [noise.pixel_sigma, noise.body_sigma]
        .iter()
        .all(|s| s.is_finite() && *s >= 0.0);
    if !(rates_ok && sigma_ok) {
        return Err(SynthError::Config {
            path: out.to_path_buf(),
            message: "detector noise rates must be within 0..=1 and its sigmas >= 0".into(),
        });
    }
    prepare_out(out)?;
    let specs = specs(cfg);
    let per_seq = cfg.frames as u64 * if cfg.unprocessed { 2 } else { 1 };
    let prog = write::Progress {
        done: AtomicU64::new(0),
        total: per_seq * specs.len() as u64,
        report: progress,
    };
    let mut truths: Vec<write::SeqTruth> = specs
        .par_iter()
        .map(|spec| {
            let sim = Simulation::new(spec, cfg.frames, cfg.coupling, cfg.image_size, noise);
            write::write_sequence(out, &sim, cfg, &prog)
        })
        .collect::<Result<_, _>>()?;
    if cfg.unprocessed {
        // One sequence at a time (the encoder runs under a process-wide malloc setting, see
        // write_unprocessed); the simulation is recomputed rather than kept (deterministic,
        // and cheap next to rendering).
        for (spec, truth) in specs.iter().zip(truths.iter_mut()) {
            let sim = Simulation::new(spec, cfg.frames, cfg.coupling, cfg.image_size, noise);
            truth.unprocessed = Some(write::write_unprocessed(out, &sim, &cfg.kinect, &prog)?);
        }
    }

    let intr = camera::Intrinsics::chest(cfg.image_size);
    let truth = Truth {
        generator: "you2me-synth",
        version: env!("CARGO_PKG_VERSION"),
        revision: REVISION,
        seed: cfg.seed,
        config: cfg,
        detector_noise: noise,
        camera: CameraTruth {
            model: "pinhole chest camera, no distortion; origin 60% of the way from SpineMid to SpineShoulder, 11 cm (x height/1.75) in front; looks along the trunk's forward axis, image up = trunk up",
            hfov_deg: camera::HFOV_DEG,
            intrinsics: intr,
            feature_intrinsics_100: intr.resized(camera::FEATURE_SIZE, camera::FEATURE_SIZE),
            pixel_convention: "0-based, pixel centres at integers, x right, y down; centre-aligned resize x100 = (x + 0.5) * 100 / W - 0.5; mirror x -> 99 - x",
            homography: match cfg.homography {
                HomographySource::Extracted => "computed from the rendered frames by you2me_features::homography (DIS flow on the 17x17 grid of the mirrored 100x100 grey frame, robust normalised DLT), maps frame n to frame n+1, divided by H11; `pairs` in the code are the exact rotation-only ones",
                HomographySource::Exact => "infinite homography of the true camera rotation: H = M K100 R_rel K100^-1 M, R_rel = R_next^T R_prev, maps mirrored 100x100 pixels of frame n to frame n+1, divided by H11",
            },
        },
        conventions: [
            "internal world: metres, +y up, floor y = 0, room [-4,4] x [0,3] x [-4,4]",
            "video time of frame N (1-based) = (N - 1) / 30 s",
            "kinect: Kinect v2 camera space (X sensor-left, Y up, Z out), then per person: shoulder width 0.1, SpineBase (0.5, 0.5, 0.5)",
            "panoptic: (x, y, z)_cm = 100 * (x, -y, -z)_world (y down, right-handed)",
            "mocap clock: mocap_s = offset_s + video_s * (1 + eps); univTime_ms = univ_zero_ms + 1000 * mocap_s",
        ],
        sequences: truths,
    };
    let path = out.join(TRUTH_FILE);
    let mut bytes = serde_json::to_vec_pretty(&truth).map_err(|e| SynthError::Json {
        path: path.clone(),
        source: e,
    })?;
    bytes.push(b'\n');
    write::write_atomic(&path, &bytes)?;

    Ok(SynthSummary {
        sequences: truth
            .sequences
            .iter()
            .map(|s| (s.capture, s.name.clone()))
            .collect(),
        frames_written: truth.sequences.iter().map(|s| s.frames as u64).sum(),
    })
}

#[cfg(test)]
mod tests;
