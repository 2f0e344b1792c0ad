//! `experiment FILE.toml`: one committed file per question, run end to end. Data sets are
//! generated (or read) and ingested, every run trained `trainings` times and scored, the
//! claims tested by the two-level paired bootstrap over test sequences and trainings, and the
//! results written as `summary.json` and the report of the first training.
//!
//! Layout of the output folder (every stage reused on a rerun when its inputs match):
//! `data/<set>/{release,data}`, `models/<set>/<run>/t<k>`, `results/<set>/t<k>/<run>`,
//! `report.md` (+ figures) and `summary.json`.

mod claims;
mod config;

pub use claims::{ClaimResult, ExperimentSummary};
pub use config::{ClaimSpec, DataSpec, Expected, Experiment, RunSpec, SynthSpec};

use crate::error::{fail, RunError};
use crate::eval::{evaluate_method, EvalRequest};
use crate::folder::ModelFolder;
use crate::progress::progress_bar;
use crate::train::train_method;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use you2me_core::{Capture, Family, MethodId};
use you2me_eval::{PredictionFrame, Protocol};

/// How to run an experiment file.
#[derive(Debug, Clone)]
pub struct ExperimentOptions {
    pub out: PathBuf,
    /// Replaces the file's seed (data and trainings alike).
    pub seed: Option<u64>,
    /// Trainings run at once.
    pub jobs: usize,
    /// Ingest every synthetic data set with `--level-kinect`, whatever the file says.
    pub level_kinect: bool,
}

/// The file that records what a reused stage was made from.
const INPUTS_FILE: &str = "inputs.json";

/// Run the experiment in `file`; returns its summary (also written to `OUT/summary.json`).
pub fn run_experiment(
    file: &Path,
    opts: &ExperimentOptions,
) -> Result<ExperimentSummary, RunError> {
    let mut exp = Experiment::read(file)?;
    if opts.level_kinect {
        exp.level_kinect()?;
    }
    let seed = opts.seed.unwrap_or(exp.seed);
    let protocol = Protocol::parse(&exp.protocol).unwrap_or(Protocol::Clean);
    let mut data_dirs = std::collections::BTreeMap::new();
    // DeconvNet reads the frames; every other method reads the features only
    let images = exp
        .runs
        .iter()
        .any(|r| MethodId::parse(&r.method).is_some_and(|m| m.family() == Family::DeconvNet));
    for (name, spec) in &exp.data {
        let dir = prepare_data(&opts.out, name, spec, seed, images)?;
        let hash = crate::read_manifest(&dir)?.data_hash();
        data_dirs.insert(name.clone(), DataSet { dir, hash });
    }
    let ctx = Context {
        exp: &exp,
        out: &opts.out,
        seed,
        protocol,
        data_dirs: &data_dirs,
    };
    // Trainings: one per (data set, run, k) that the report or a claim uses, several at once
    // with --jobs.
    let mut jobs = Vec::new();
    for set in exp.data.keys() {
        for run in exp.runs.iter().filter(|r| needed_on(&exp, set, r)) {
            for k in 0..exp.trainings {
                jobs.push(Job { set, run, k });
            }
        }
    }
    let pb = progress_bar(jobs.len() as u64, "train");
    let train = |job: &Job<'_>| {
        pb.set_message(job.to_string());
        let r = ctx.train(job);
        pb.inc(1);
        r
    };
    if opts.jobs <= 1 {
        // in order, each training free to use every core
        jobs.iter().try_for_each(train)?;
    } else {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(opts.jobs)
            .build()
            .map_err(|e| RunError::Invalid(format!("cannot start {} jobs: {e}", opts.jobs)))?;
        pool.install(|| jobs.par_iter().try_for_each(train))?;
    }
    pb.finish_and_clear();
    // Scoring, in order (each eval is parallel inside).
    let pb = progress_bar(jobs.len() as u64, "eval");
    for job in &jobs {
        pb.set_message(job.to_string());
        ctx.eval(job)?;
        pb.inc(1);
    }
    pb.finish_and_clear();
    let mut summary = claims::test_claims(&exp, &opts.out, seed)?;
    summary.level_kinect = opts.level_kinect;
    you2me_core::atomic::write_json(&opts.out.join("summary.json"), &summary)?;
    let dirs: Vec<PathBuf> = exp
        .runs
        .iter()
        .map(|r| results_dir(&opts.out, exp.main_data(), &r.name, 0))
        .collect();
    let metrics = you2me_reports::load_results(&dirs)?;
    let extras = you2me_reports::load_extras(&dirs)?;
    let options = you2me_reports::ReportOptions {
        latex: false,
        lead: Some(summary.to_markdown(exp.description.as_deref())),
    };
    you2me_reports::write_report_with(&metrics, &extras, &opts.out, options)?;
    Ok(summary)
}

/// The ingested data folder of a data set, generated and ingested unless it already is from
/// the same parameters.
fn prepare_data(
    out: &Path,
    name: &str,
    spec: &DataSpec,
    seed: u64,
    images: bool,
) -> Result<PathBuf, RunError> {
    if let Some(path) = &spec.path {
        return Ok(path.clone());
    }
    let Some(synth) = &spec.synth else {
        fail!("data.{name}: neither synth nor path");
    };
    let root = out.join("data").join(name);
    let (release, data) = (root.join("release"), root.join("data"));
    let mut inputs = serde_json::json!({
        "synth": synth,
        "seed": seed,
        "tool_version": you2me_core::TOOL_VERSION,
        "generator_revision": you2me_synth::REVISION,
    });
    if images {
        // only then, so that the inputs of a data set without images stay what they were
        inputs["images"] = serde_json::Value::Bool(true);
    }
    if same_inputs(&root, &inputs) && data.join("manifest.json").exists() {
        return Ok(data);
    }
    // a stale folder of other parameters: start from nothing (ingest keeps files it did not write)
    for dir in [&release, &data] {
        if dir.exists() {
            std::fs::remove_dir_all(dir).map_err(|source| RunError::Io {
                path: dir.to_path_buf(),
                source,
            })?;
        }
    }
    let captures = synth
        .captures
        .iter()
        .filter_map(|c| Capture::parse(c))
        .collect();
    let cfg = you2me_synth::SynthConfig {
        seed,
        captures,
        sequences_per_activity: synth.sequences_per_activity,
        frames: synth.frames,
        coupling: synth.coupling,
        sitting: synth.sitting,
        kinect_roll_deg: synth.kinect_roll_deg,
        sequences_per_session: synth.sequences_per_session,
        homography: you2me_synth::HomographySource::parse(&synth.homography).unwrap_or_default(),
        imaging: you2me_synth::Imaging {
            exposure_sd: synth.exposure_sd,
            shutter: synth.shutter,
        },
        kinect: you2me_synth::KinectNoise {
            jitter_m: synth.kinect_jitter_m,
            outlier_rate: synth.kinect_outlier_rate,
            inferred: synth.kinect_inferred,
            facing_away: synth.kinect_facing_away,
            ..Default::default()
        },
        ..Default::default()
    };
    let noise = you2me_synth::DetectorNoise {
        self_occlusion: synth.self_occlusion,
        swap_rate: synth.swap_rate,
        pixel_sigma: synth.keypoint_pixel_sigma,
        body_sigma: synth.keypoint_body_sigma,
        ..Default::default()
    };
    let pb = progress_bar(0, "synth");
    you2me_synth::generate_with_noise(&release, &cfg, &noise, &|done, total| {
        pb.set_length(total);
        pb.set_position(done);
    })
    .map_err(|e| RunError::Invalid(format!("data.{name}: {e}")))?;
    pb.finish_and_clear();
    let pb = progress_bar(0, "ingest");
    let scene = you2me_ingest::scene::SceneSpec::parse(&synth.scene)
        .and_then(|spec| you2me_ingest::scene::Scene::load(&spec))
        .map_err(|e| RunError::Invalid(format!("data.{name}: {e}")))?;
    let opts = you2me_ingest::IngestOptions {
        no_images: !images,
        scene,
        level_kinect: synth.level_kinect,
        ..Default::default()
    };
    you2me_ingest::ingest(&release, &data, &opts, &|done, total, seq| {
        pb.set_length(total);
        pb.set_position(done);
        pb.set_message(seq.to_string());
    })
    .map_err(|e| RunError::Invalid(format!("data.{name}: {e}")))?;
    pb.finish_and_clear();
    write_inputs(&root, &inputs)?;
    Ok(data)
}

fn model_dir(out: &Path, set: &str, run: &str, k: usize) -> PathBuf {
    out.join("models").join(set).join(run).join(format!("t{k}"))
}

fn results_dir(out: &Path, set: &str, run: &str, k: usize) -> PathBuf {
    out.join("results")
        .join(set)
        .join(format!("t{k}"))
        .join(run)
}

/// The run whose model `run` uses: itself, or (for a run that only changes the o_t source at
/// test time) the first run of the same method and configuration trained with `openpose`.
fn model_owner<'e>(exp: &'e Experiment, run: &'e RunSpec) -> &'e RunSpec {
    exp.runs
        .iter()
        .find(|r| r.method == run.method && r.config == run.config && r.ot_source == "openpose")
        .unwrap_or(run)
}

/// Whether `run` is trained and scored on data set `set`: every run is on the main set (the
/// report's), and on another set when a claim compares it there (as its data or its control),
/// or when it trains the model of a run that is.
fn needed_on(exp: &Experiment, set: &str, run: &RunSpec) -> bool {
    let compared = |r: &RunSpec| {
        exp.claims.iter().any(|c| {
            let on = c.data.as_deref().unwrap_or(exp.main_data()) == set
                || c.control.as_deref() == Some(set);
            on && (c.a == r.name || c.b == r.name)
        })
    };
    set == exp.main_data()
        || compared(run)
        || exp
            .runs
            .iter()
            .any(|r| compared(r) && std::ptr::eq(model_owner(exp, r), run))
}

fn config_json(run: &RunSpec) -> Result<Option<serde_json::Value>, RunError> {
    run.config_json().map_err(RunError::Invalid)
}

/// One training (and its scoring) of an experiment: run `run` on data set `set`, training `k`.
struct Job<'e> {
    set: &'e str,
    run: &'e RunSpec,
    k: usize,
}

impl std::fmt::Display for Job<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}/t{}", self.set, self.run.name, self.k)
    }
}

/// A prepared data set: its ingested folder and the hash of its manifest, read once.
struct DataSet {
    dir: PathBuf,
    hash: String,
}

/// What every job of one experiment shares.
struct Context<'e> {
    exp: &'e Experiment,
    out: &'e Path,
    seed: u64,
    protocol: Protocol,
    data_dirs: &'e std::collections::BTreeMap<String, DataSet>,
}

impl Context<'_> {
    /// Train the job's model unless a model of the same inputs is there.
    fn train(&self, job: &Job<'_>) -> Result<(), RunError> {
        let (exp, out, seed, run, k) = (self.exp, self.out, self.seed, job.run, job.k);
        let (set, data) = (job.set, &self.data_dirs[job.set]);
        let (data, data_hash) = (&data.dir, &data.hash);
        if !std::ptr::eq(model_owner(exp, run), run) {
            return Ok(()); // trained by its owner
        }
        let dir = model_dir(out, set, &run.name, k);
        let inputs = serde_json::json!({
            "method": run.method,
            "config": config_json(run)?,
            "training_seed": seed + k as u64,
            "split": exp.split,
            "data_hash": data_hash,
            "tool_version": you2me_core::TOOL_VERSION,
        });
        if ModelFolder::new(&dir).is_complete() && same_inputs(&dir, &inputs) {
            return Ok(());
        }
        let Some(method) = MethodId::parse(&run.method) else {
            fail!("run {}: unknown method {:?}", run.name, run.method);
        };
        let config = config_json(run)?;
        train_method(data, method, &exp.split, config, &dir, seed + k as u64)?;
        write_inputs(&dir, &inputs)
    }

    /// Score the job's model unless results of the same inputs are there.
    fn eval(&self, job: &Job<'_>) -> Result<(), RunError> {
        let (exp, out, seed, run, k) = (self.exp, self.out, self.seed, job.run, job.k);
        let (set, data, protocol) = (job.set, &self.data_dirs[job.set].dir, self.protocol);
        let owner = model_owner(exp, run);
        let model = model_dir(out, set, &owner.name, k);
        let dir = results_dir(out, set, &run.name, k);
        let model_inputs = std::fs::read_to_string(model.join(INPUTS_FILE)).unwrap_or_default();
        let inputs = serde_json::json!({
            "model": model_inputs,
            "ot_source": run.ot_source,
            "protocol": protocol.name(),
            "bootstrap": exp.bootstrap,
            "seed": seed,
            "tool_version": you2me_core::TOOL_VERSION,
        });
        if dir.join("metrics.json").exists() && same_inputs(&dir, &inputs) {
            return Ok(());
        }
        let Some(method) = MethodId::parse(&run.method) else {
            fail!("run {}: unknown method {:?}", run.name, run.method);
        };
        let parent = dir.parent().map(Path::to_path_buf).unwrap_or_default();
        let results = evaluate_method(&EvalRequest {
            data,
            method,
            model: Some(model),
            predictions: None,
            protocols: vec![protocol],
            split: &exp.split,
            sequences: None,
            ot_source: &run.ot_source,
            prediction_frame: PredictionFrame::Capture,
            bootstrap: exp.bootstrap,
            seed,
            write_mcap: None,
            label: Some(run.name.clone()),
        })?;
        for r in &results {
            r.write(&parent)?;
        }
        write_inputs(&dir, &inputs)
    }
}

fn same_inputs(dir: &Path, inputs: &serde_json::Value) -> bool {
    std::fs::read_to_string(dir.join(INPUTS_FILE))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .is_some_and(|v| &v == inputs)
}

fn write_inputs(dir: &Path, inputs: &serde_json::Value) -> Result<(), RunError> {
    Ok(you2me_core::atomic::write_json(
        &dir.join(INPUTS_FILE),
        inputs,
    )?)
}

#[cfg(test)]
mod tests {
    use super::*;

    const FILE: &str = r#"
name = "t"
[data.main]
synth = {}
[data.control]
synth = { coupling = 0.0 }
[[run]]
name = "stand"
method = "stand"
[[run]]
name = "ours"
method = "ours"
[[run]]
name = "ours-zero"
method = "ours"
ot_source = "zero"
[[run]]
name = "graph"
method = "motiongraph"
[[claim]]
name = "zero o_t, interaction"
a = "stand"
b = "ours-zero"
capture = "kinect"
part = "all"
expected = "a<b"
control = "control"
"#;

    #[test]
    fn a_run_is_trained_on_a_second_set_only_when_a_claim_needs_it_there() {
        let exp: Experiment = toml::from_str(FILE).unwrap();
        let run = |n: &str| exp.runs.iter().find(|r| r.name == n).unwrap();
        for r in &exp.runs {
            assert!(needed_on(&exp, "main", r), "{} on the report's set", r.name);
        }
        assert!(needed_on(&exp, "control", run("stand")));
        assert!(
            needed_on(&exp, "control", run("ours-zero")),
            "compared there"
        );
        assert!(
            needed_on(&exp, "control", run("ours")),
            "trains ours-zero's model"
        );
        assert!(!needed_on(&exp, "control", run("graph")));
    }
}
