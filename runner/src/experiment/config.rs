//! An experiment file (TOML): the data, the runs (methods and variants with their configs),
//! how many trainings, the protocol and the claims to test. `experiments/*.toml` are the
//! committed ones; docs/INTERFACE.md documents the keys.

use crate::error::RunError;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use you2me_core::{Capture, MethodId};
use you2me_eval::Protocol;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Experiment {
    pub name: String,
    /// Markdown placed at the top of the report: what the experiment asks, where to go next.
    pub description: Option<String>,
    /// Seed of the data and of the first training (`--seed` replaces it).
    #[serde(default = "one")]
    pub seed: u64,
    /// `clean` (default) or `you2me`.
    #[serde(default = "clean")]
    pub protocol: String,
    /// Trainings per run, with training seeds `seed`, `seed + 1`, ...
    #[serde(default = "one_usize")]
    pub trainings: usize,
    /// Bootstrap resamples of every interval and test.
    #[serde(default = "resamples")]
    pub bootstrap: u32,
    /// The split (`alternating`, `auto`, a built-in name or a TOML file).
    #[serde(default = "alternating")]
    pub split: String,
    /// Data sets by name; the first by name, or `main`, is the report's.
    pub data: BTreeMap<String, DataSpec>,
    #[serde(rename = "run")]
    pub runs: Vec<RunSpec>,
    #[serde(default, rename = "claim")]
    pub claims: Vec<ClaimSpec>,
}

/// A data set: generated (`synth`) or an ingested data folder (`path`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataSpec {
    pub synth: Option<SynthSpec>,
    pub path: Option<PathBuf>,
}

/// The synthetic generator's parameters (`you2me-bench synth`'s flags).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SynthSpec {
    #[serde(default = "two")]
    pub sequences_per_activity: usize,
    #[serde(default = "frames")]
    pub frames: usize,
    #[serde(default = "one_f64")]
    pub coupling: f64,
    #[serde(default = "both")]
    pub captures: Vec<String>,
    #[serde(default = "yes")]
    pub self_occlusion: bool,
    /// Whether people sit (`you2me_synth::SynthConfig::sitting`; `false` is a control). Left
    /// out of the cached inputs when true, so that existing data sets stay reusable.
    #[serde(default = "yes", skip_serializing_if = "is_true")]
    pub sitting: bool,
    /// `extracted` (the extractor on the rendered frames) or `exact` (rotation only).
    #[serde(default = "extracted")]
    pub homography: String,
    /// The camera's exposure drift (sd of the log gain) and shutter share of the frame
    /// interval (motion blur): `you2me_synth::Imaging`.
    #[serde(default = "exposure_sd")]
    pub exposure_sd: f64,
    #[serde(default = "shutter")]
    pub shutter: f64,
    /// OpenPose left/right swaps per detection: `you2me_synth::DetectorNoise::swap_rate`.
    #[serde(default = "swap_rate")]
    pub swap_rate: f64,
    /// OpenPose's keypoint noise: the resolution floor in pixels and the size-relative part in
    /// units of COCO's spreads (`you2me_synth::DetectorNoise::{pixel_sigma, body_sigma}`).
    #[serde(default = "keypoint_pixel_sigma")]
    pub keypoint_pixel_sigma: f64,
    #[serde(default = "keypoint_body_sigma")]
    pub keypoint_body_sigma: f64,
    /// The Kinect tracker's errors in the Kinect ground truth: `you2me_synth::KinectNoise`
    /// (per-frame jitter of the limb joints in metres, inferred hidden joints, backs taken
    /// for fronts).
    #[serde(default = "kinect_jitter_m")]
    pub kinect_jitter_m: f64,
    #[serde(default = "kinect_outlier_rate")]
    pub kinect_outlier_rate: f64,
    #[serde(default = "yes")]
    pub kinect_inferred: bool,
    #[serde(default = "yes")]
    pub kinect_facing_away: bool,
    /// The Kinects' largest roll about their optical axis, degrees
    /// (`you2me_synth::SynthConfig::kinect_roll_deg`; by default the synth's default,
    /// `you2me_synth::KINECT_ROLL_DEFAULT_DEG`). Left out of the cached inputs when 0, so that
    /// data sets generated with level sensors stay reusable.
    #[serde(default = "kinect_roll_deg", skip_serializing_if = "is_zero")]
    pub kinect_roll_deg: f64,
    /// Sequences per recording session (`you2me_synth::SynthConfig::sequences_per_session`).
    /// Left out of the cached inputs when 1.
    #[serde(default = "one_usize", skip_serializing_if = "is_one")]
    pub sequences_per_session: usize,
    /// The built-in scene feature the data set is ingested with (`ingest --scene`):
    /// `thumbnail` or `gradients`. Left out of the cached inputs when `thumbnail`.
    #[serde(default = "thumbnail", skip_serializing_if = "is_thumbnail")]
    pub scene: String,
    /// Ingest with `--level-kinect` (each Kinect stream turned so that its floor's estimated
    /// normal is the capture's up). Left out of the cached inputs when false.
    #[serde(default, skip_serializing_if = "is_false")]
    pub level_kinect: bool,
}

/// One row of the experiment: a method, its configuration and its o_t source at test time.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    /// The row's name in claims, results and the report (unique).
    pub name: String,
    pub method: String,
    /// The method's JSON configuration, as a TOML table (`{ preset = "small" }`).
    pub config: Option<toml::Value>,
    #[serde(default = "openpose")]
    pub ot_source: String,
}

impl RunSpec {
    /// The method's configuration as the JSON value the method crates read.
    pub(crate) fn config_json(&self) -> Result<Option<serde_json::Value>, String> {
        self.config
            .as_ref()
            .map(serde_json::to_value)
            .transpose()
            .map_err(|e| format!("run {}: config: {e}", self.name))
    }
}

/// A comparison to test: `a` against `b` on one capture and body part.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClaimSpec {
    pub name: String,
    pub a: String,
    pub b: String,
    pub capture: String,
    pub part: String,
    /// `a<b`, `a>b`, or `none` (reported without a claim).
    pub expected: String,
    /// The data set (default: the report's).
    pub data: Option<String>,
    /// A control data set: the claim is then the interaction, the gap on `data` minus the
    /// gap on `control`.
    pub control: Option<String>,
}

fn one() -> u64 {
    1
}
fn one_usize() -> usize {
    1
}
fn two() -> usize {
    2
}
fn frames() -> usize {
    300
}
fn kinect_roll_deg() -> f64 {
    you2me_synth::KINECT_ROLL_DEFAULT_DEG
}
fn one_f64() -> f64 {
    1.0
}
fn extracted() -> String {
    "extracted".into()
}

fn is_true(b: &bool) -> bool {
    *b
}

fn is_false(b: &bool) -> bool {
    !b
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

fn is_one(n: &usize) -> bool {
    *n == 1
}

fn thumbnail() -> String {
    "thumbnail".into()
}

fn is_thumbnail(s: &str) -> bool {
    s == "thumbnail"
}
fn yes() -> bool {
    true
}
fn exposure_sd() -> f64 {
    you2me_synth::Imaging::default().exposure_sd
}
fn shutter() -> f64 {
    you2me_synth::Imaging::default().shutter
}
fn swap_rate() -> f64 {
    you2me_synth::DetectorNoise::default().swap_rate
}
fn keypoint_pixel_sigma() -> f64 {
    you2me_synth::DetectorNoise::default().pixel_sigma
}
fn keypoint_body_sigma() -> f64 {
    you2me_synth::DetectorNoise::default().body_sigma
}
fn kinect_jitter_m() -> f64 {
    you2me_synth::KinectNoise::default().jitter_m
}
fn kinect_outlier_rate() -> f64 {
    you2me_synth::KinectNoise::default().outlier_rate
}
fn resamples() -> u32 {
    2000
}
fn clean() -> String {
    "clean".into()
}
fn openpose() -> String {
    "openpose".into()
}
fn alternating() -> String {
    "alternating".into()
}
fn both() -> Vec<String> {
    vec!["kinect".into(), "panoptic".into()]
}

/// What a claim's `expected` asks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Expected {
    Less,
    Greater,
    None,
}

impl Expected {
    pub fn parse(s: &str) -> Option<Expected> {
        match s {
            "a<b" => Some(Expected::Less),
            "a>b" => Some(Expected::Greater),
            "none" => Some(Expected::None),
            _ => None,
        }
    }
}

impl Experiment {
    /// Ingest every synthetic data set with `--level-kinect` (`experiment --level-kinect`).
    /// A data set read from a folder is already ingested, so it cannot be levelled here.
    pub fn level_kinect(&mut self) -> Result<(), RunError> {
        for (name, spec) in &mut self.data {
            match &mut spec.synth {
                Some(synth) => synth.level_kinect = true,
                None => {
                    return Err(RunError::Invalid(format!(
                        "data.{name}: --level-kinect levels synthetic data sets; ingest the \
                         folder with `ingest --level-kinect` instead"
                    )))
                }
            }
        }
        Ok(())
    }

    /// Read and check an experiment file; errors name the file and what is wrong.
    pub fn read(path: &Path) -> Result<Experiment, RunError> {
        let bad = |m: String| RunError::Invalid(format!("{}: {m}", path.display()));
        let text = std::fs::read_to_string(path).map_err(|source| RunError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let exp: Experiment = toml::from_str(&text).map_err(|e| bad(e.to_string()))?;
        exp.check().map_err(bad)?;
        Ok(exp)
    }

    fn check(&self) -> Result<(), String> {
        if Protocol::parse(&self.protocol).is_none() {
            return Err(format!("protocol {:?}: clean or you2me", self.protocol));
        }
        if self.trainings == 0 || self.bootstrap == 0 {
            return Err("trainings and bootstrap must be at least 1".into());
        }
        if self.data.is_empty() {
            return Err("no [data.NAME] table".into());
        }
        for (name, d) in &self.data {
            match (&d.synth, &d.path) {
                (Some(s), None) => {
                    for c in &s.captures {
                        if Capture::parse(c).is_none() {
                            return Err(format!("data.{name}: unknown capture {c:?}"));
                        }
                    }
                    if you2me_synth::HomographySource::parse(&s.homography).is_none() {
                        return Err(format!(
                            "data.{name}: homography {:?}: extracted or exact",
                            s.homography
                        ));
                    }
                    if !(0.0..=you2me_synth::KINECT_ROLL_MAX_DEG).contains(&s.kinect_roll_deg) {
                        return Err(format!(
                            "data.{name}: kinect_roll_deg {} must be within 0..={}",
                            s.kinect_roll_deg,
                            you2me_synth::KINECT_ROLL_MAX_DEG
                        ));
                    }
                    let built_in = you2me_ingest::scene::SceneSpec::parse(&s.scene)
                        .is_ok_and(|spec| spec.is_built_in());
                    if !built_in {
                        return Err(format!(
                            "data.{name}: scene {:?}: thumbnail or gradients",
                            s.scene
                        ));
                    }
                    if s.sequences_per_session == 0 {
                        return Err(format!(
                            "data.{name}: sequences_per_session must be at least 1"
                        ));
                    }
                    if s.frames < 20 || s.sequences_per_activity == 0 {
                        return Err(format!(
                            "data.{name}: frames must be at least 20 and sequences_per_activity \
                             at least 1"
                        ));
                    }
                }
                (None, Some(_)) => {}
                _ => return Err(format!("data.{name}: give exactly one of synth or path")),
            }
        }
        let mut names = BTreeSet::new();
        for r in &self.runs {
            if !names.insert(r.name.as_str()) {
                return Err(format!("run {:?} is named twice", r.name));
            }
            if r.name.is_empty() || r.name.contains(['/', '\\']) || r.name.starts_with('.') {
                return Err(format!("run name {:?} cannot be a folder name", r.name));
            }
            let Some(m) = MethodId::parse(&r.method) else {
                return Err(format!("run {}: unknown method {:?}", r.name, r.method));
            };
            if m == MethodId::External {
                return Err(format!("run {}: `external` has no training to run", r.name));
            }
            let config = r.config_json()?;
            crate::registry::check_config(m, config.as_ref())
                .map_err(|e| format!("run {}: {e}", r.name))?;
            if !crate::OT_SOURCES.contains(&r.ot_source.as_str()) {
                return Err(format!(
                    "run {}: unknown ot_source {:?}",
                    r.name, r.ot_source
                ));
            }
        }
        if self.runs.is_empty() {
            return Err("no [[run]]".into());
        }
        for c in &self.claims {
            for side in [&c.a, &c.b] {
                if !names.contains(side.as_str()) {
                    return Err(format!("claim {:?}: no run named {side:?}", c.name));
                }
            }
            if Capture::parse(&c.capture).is_none() {
                return Err(format!(
                    "claim {:?}: unknown capture {:?}",
                    c.name, c.capture
                ));
            }
            if !["upper", "lower", "all"].contains(&c.part.as_str()) {
                return Err(format!("claim {:?}: part is upper, lower or all", c.name));
            }
            if Expected::parse(&c.expected).is_none() {
                return Err(format!("claim {:?}: expected is a<b, a>b or none", c.name));
            }
            for d in [&c.data, &c.control].into_iter().flatten() {
                if !self.data.contains_key(d) {
                    return Err(format!("claim {:?}: no data set {d:?}", c.name));
                }
            }
        }
        Ok(())
    }

    /// The data set the report shows and claims use by default.
    pub fn main_data(&self) -> &str {
        if self.data.contains_key("main") {
            "main"
        } else {
            self.data
                .keys()
                .next()
                .map(String::as_str)
                .unwrap_or("main")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_committed_experiments_read_and_check() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../experiments");
        let mut n = 0;
        for e in std::fs::read_dir(&dir).unwrap().flatten() {
            let p = e.path();
            if p.extension().is_some_and(|x| x == "toml") {
                let exp = Experiment::read(&p).unwrap_or_else(|e| panic!("{e}"));
                assert!(!exp.runs.is_empty(), "{}", p.display());
                n += 1;
            }
        }
        assert!(n >= 4, "experiments missing in {}", dir.display());
    }

    #[test]
    fn level_kinect_levels_every_synthetic_data_set_and_refuses_a_folder() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../experiments");
        let mut exp = Experiment::read(&dir.join("orderings.toml")).unwrap();
        assert!(exp
            .data
            .values()
            .all(|d| !d.synth.as_ref().unwrap().level_kinect));
        exp.level_kinect().unwrap();
        assert_eq!(exp.data.len(), 2);
        assert!(exp
            .data
            .values()
            .all(|d| d.synth.as_ref().unwrap().level_kinect));
        let tmp = tempfile::tempdir().unwrap();
        let file = tmp.path().join("folder.toml");
        let text = "name = \"x\"\n[data.main]\npath = \"DATA\"\n[[run]]\nname = \"s\"\nmethod = \"stand\"\n";
        std::fs::write(&file, text).unwrap();
        let err = Experiment::read(&file).unwrap().level_kinect().unwrap_err();
        assert!(err.to_string().contains("data.main"), "{err}");
    }

    #[test]
    fn mistakes_are_errors_naming_the_file_and_the_key() {
        let dir = tempfile::tempdir().unwrap();
        let base =
            "name = \"x\"\n[data.main]\nsynth = {}\n[[run]]\nname = \"s\"\nmethod = \"stand\"\n";
        for (extra, says) in [
            ("[[claim]]\nname = \"c\"\na = \"s\"\nb = \"t\"\ncapture = \"kinect\"\npart = \"all\"\nexpected = \"a<b\"\n", "no run named \"t\""),
            ("[[claim]]\nname = \"c\"\na = \"s\"\nb = \"s\"\ncapture = \"kinect\"\npart = \"feet\"\nexpected = \"a<b\"\n", "part is upper"),
            ("[[claim]]\nname = \"c\"\na = \"s\"\nb = \"s\"\ncapture = \"kinect\"\npart = \"all\"\nexpected = \"a<<b\"\n", "expected is"),
            ("[[run]]\nname = \"s\"\nmethod = \"sit\"\n", "named twice"),
            ("[[run]]\nname = \"e\"\nmethod = \"nope\"\n", "unknown method"),
            ("trainingz = 3\n", "unknown field"),
            (
                "[[run]]\nname = \"o\"\nmethod = \"ours\"\nconfig = { own_feedback = true, prev_noise = 0.3 }\n",
                "run o: ",
            ),
            (
                "[[run]]\nname = \"d\"\nmethod = \"deconvnet\"\nconfig = { epochs = 0 }\n",
                "run d: ",
            ),
            (
                "[data.rolled]\nsynth = { kinect_roll_deg = 90.0 }\n",
                "data.rolled: kinect_roll_deg 90",
            ),
            (
                "[data.resnet]\nsynth = { scene = \"resnet\" }\n",
                "data.resnet: scene \"resnet\"",
            ),
        ] {
            let p = dir.path().join("bad.toml");
            let text = if extra.starts_with("trainingz") {
                format!("{extra}{base}")
            } else {
                format!("{base}{extra}")
            };
            std::fs::write(&p, text).unwrap();
            let e = Experiment::read(&p).unwrap_err().to_string();
            assert!(e.contains("bad.toml") && e.contains(says), "{says}: {e}");
        }
    }
}
