//! train, eval, report and demo: the glue between the library crates.

use crate::cli::*;
use crate::commands::{ingest_tree, progress_bar, run_synth, CmdResult, Failure};
use anyhow::{anyhow, bail, Context};
use std::path::{Path, PathBuf};
use you2me_core::format::{load_sequence, SequenceData, SequenceMeta};

use you2me_core::manifest::Manifest;
use you2me_core::skeleton::dist;
use you2me_core::{Capture, Pose};
use you2me_eval::{EvalOptions, PredictionFrame, Protocol, Split};

/// The baselines trained by `you2me-baselines`.
pub const BASELINES: [&str; 4] = ["stand", "sit", "motiongraph", "motiongraph2"];

pub fn all_methods() -> Vec<&'static str> {
    let mut v: Vec<&str> = BASELINES.to_vec();
    v.push("deconvnet");
    v.extend_from_slice(you2me_model::METHODS);
    v.push("external");
    v
}

fn check_method(name: &str) -> Result<(), Failure> {
    if all_methods().contains(&name) {
        Ok(())
    } else {
        Err(Failure::Usage(format!(
            "unknown method {name:?}; one of: {}",
            all_methods().join(", ")
        )))
    }
}

/// `auto`: the unofficial split of public derivatives when the data are the real release
/// (every sequence is listed in it), otherwise `alternating`.
/// `alternating`: within each capture and activity, sequences sorted by name go to train and
/// test in turn (first to train). Other names: the eval crate's built-in splits or a TOML file.
pub fn resolve_split(name: &str, manifest: &Manifest) -> anyhow::Result<Split> {
    if name == "auto" || name == "alternating" {
        if name == "auto" {
            if let Some(s) = you2me_eval::builtin_split(you2me_eval::DEFAULT_SPLIT) {
                if manifest.sequences.iter().all(|e| {
                    s.in_train(e.capture, &e.sequence) || s.in_test(e.capture, &e.sequence)
                }) {
                    return Ok(s);
                }
            }
        }
        let mut train = Vec::new();
        let mut test = Vec::new();
        for capture in Capture::ALL {
            for activity in you2me_core::Activity::ALL {
                let mut names: Vec<&str> = manifest
                    .sequences
                    .iter()
                    .filter(|e| e.capture == capture && e.activity == activity)
                    .map(|e| e.sequence.as_str())
                    .collect();
                names.sort();
                for (i, n) in names.into_iter().enumerate() {
                    if i % 2 == 0 {
                        train.push(n.to_string())
                    } else {
                        test.push(n.to_string())
                    }
                }
            }
        }
        return Ok(Split {
            name: "alternating".into(),
            train,
            test,
            official: false,
            everything: false,
        });
    }
    if let Some(s) = you2me_eval::builtin_split(name) {
        return Ok(s);
    }
    let p = Path::new(name);
    if p.exists() {
        return Ok(you2me_eval::load_split(p)?);
    }
    bail!(
        "unknown split {name:?}: use auto, alternating, {}, or a TOML file",
        you2me_eval::BUILTIN_SPLITS.join(", ")
    )
}

fn read_manifest(data: &Path) -> anyhow::Result<Manifest> {
    let p = data.join("manifest.json");
    if !p.exists() {
        bail!(
            "{}: no manifest; run `you2me-bench ingest RELEASE_ROOT --out {}` first",
            p.display(),
            data.display()
        );
    }
    Ok(Manifest::read(&p)?)
}

fn load_selected(
    data: &Path,
    manifest: &Manifest,
    pick: impl Fn(Capture, &str) -> bool,
) -> anyhow::Result<Vec<SequenceData>> {
    let chosen: Vec<_> = manifest
        .sequences
        .iter()
        .filter(|e| pick(e.capture, &e.sequence))
        .collect();
    let pb = progress_bar(chosen.len() as u64, "load");
    let mut out = Vec::with_capacity(chosen.len());
    for e in chosen {
        pb.set_message(e.sequence.clone());
        out.push(load_sequence(&data.join(&e.file))?);
        pb.inc(1);
    }
    pb.finish_and_clear();
    Ok(out)
}

fn read_config(path: &Option<PathBuf>) -> anyhow::Result<Option<serde_json::Value>> {
    match path {
        None => Ok(None),
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("{}", p.display()))?;
            Ok(Some(serde_json::from_str(&text).with_context(|| {
                format!("{}: invalid JSON", p.display())
            })?))
        }
    }
}

pub fn train_method(
    data: &Path,
    method: &str,
    split: &str,
    config: Option<serde_json::Value>,
    out: &Path,
    seed: u64,
) -> anyhow::Result<()> {
    let manifest = read_manifest(data)?;
    let split = resolve_split(split, &manifest)?;
    let train = load_selected(data, &manifest, |c, s| split.in_train(c, s))?;
    if train.is_empty() {
        bail!(
            "split {} has no training sequence in {}",
            split.name,
            data.display()
        );
    }
    let t0 = std::time::Instant::now();
    // wall-clock time lives in timing.json, outside the byte-identical model card
    let write_timing = |seconds: f64| -> anyhow::Result<()> {
        Ok(you2me_core::atomic::write_json(
            &out.join("timing.json"),
            &serde_json::json!({"training_seconds": seconds}),
        )?)
    };
    if BASELINES.contains(&method) {
        let card = you2me_baselines::train_baseline(method, &train, config.as_ref(), seed, out)?;
        write_timing(card.training_seconds)?;
    } else if you2me_model::METHODS.contains(&method) {
        let pb = progress_bar(0, method);
        let card = you2me_model::train(
            method,
            &train,
            config.as_ref(),
            seed,
            out,
            &|epoch, total, loss| {
                pb.set_length(total as u64);
                pb.set_position(epoch as u64);
                pb.set_message(format!("loss {loss:.3}"));
            },
        );
        pb.finish_and_clear();
        card?;
    } else if method == "deconvnet" {
        let mut with_frames = Vec::with_capacity(train.len());
        for seq in train {
            let e = manifest
                .find(seq.meta.capture, &seq.meta.sequence)
                .ok_or_else(|| anyhow!("{} vanished from the manifest", seq.meta.sequence))?;
            let jpegs = you2me_core::format::load_images(&data.join(&e.file))?;
            with_frames.push((seq, jpegs));
        }
        let pb = progress_bar(0, method);
        let card = you2me_deconvnet::train(
            &with_frames,
            config.as_ref(),
            seed,
            out,
            &|epoch, total, loss| {
                pb.set_length(total as u64);
                pb.set_position(epoch as u64);
                pb.set_message(format!("loss {loss:.3}"));
            },
        );
        pb.finish_and_clear();
        write_timing(card?.training_seconds)?;
        eprintln!(
            "trained {method} on {} sequence(s) of split {} in {:.1} s",
            with_frames.len(),
            split.name,
            t0.elapsed().as_secs_f64()
        );
        return Ok(());
    } else {
        unreachable_method(method)?;
    }
    eprintln!(
        "trained {method} on {} sequence(s) of split {} in {:.1} s",
        train.len(),
        split.name,
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

fn unreachable_method(method: &str) -> anyhow::Result<()> {
    match method {
        "external" => {
            bail!("`external` is not trained: give its predictions to eval with --predictions")
        }
        _ => bail!("unknown method {method}"),
    }
}

pub fn train(a: TrainArgs) -> CmdResult {
    check_method(&a.method)?;
    if a.method == "external" {
        return Err(Failure::Usage(
            "`external` is not trained: give its predictions to eval with --predictions".into(),
        ));
    }
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| a.data.join("models").join(&a.method));
    let config = read_config(&a.config)?;
    train_method(&a.data, &a.method, &a.split, config, &out, a.seed)?;
    println!("model -> {}", out.display());
    Ok(())
}

/// A trained method, loaded.
enum Loaded {
    Baseline(Box<dyn you2me_baselines::Method>),
    Model(you2me_model::You2MeModel),
    /// The network; its stepper reads each sequence's frames as it predicts.
    Deconv(you2me_deconvnet::DeconvNet),
    External(PathBuf),
}

/// The `--ot-source random` partner of `seq`: another sequence of another activity of the same
/// capture among `pool` (the test sequences), first by name.
fn random_partner<'m>(
    meta: &SequenceMeta,
    pool: &[&'m you2me_core::manifest::ManifestEntry],
) -> anyhow::Result<&'m you2me_core::manifest::ManifestEntry> {
    pool.iter()
        .filter(|e| e.capture == meta.capture && e.activity != meta.activity)
        .min_by(|a, b| a.sequence.cmp(&b.sequence))
        .copied()
        .ok_or_else(|| {
            anyhow!(
                "--ot-source random: no sequence of another activity for {}",
                meta.sequence
            )
        })
}

fn ot_source(
    model: &you2me_model::You2MeModel,
    name: &str,
    meta: &SequenceMeta,
    partner: Option<&SequenceData>,
) -> anyhow::Result<you2me_model::OtSource> {
    use you2me_model::OtSource;
    Ok(match name {
        "openpose" => OtSource::OpenPose,
        "gt3d" => OtSource::GroundTruth3d,
        "still" => OtSource::Still,
        "zero" => OtSource::Zero,
        "random" => {
            let other = partner.ok_or_else(|| {
                anyhow!(
                    "--ot-source random: no partner sequence for {}",
                    meta.sequence
                )
            })?;
            OtSource::Random {
                rows: model.random_ot_rows(meta.capture, other)?,
            }
        }
        other => bail!("unknown --ot-source {other:?}"),
    })
}

/// Predictions of a block of frames, in person-centric coordinates (every method here) or, for
/// `external`, in the coordinates the user declared. Whole sequences are predicted only by a
/// method without a stepper.
struct BlockPrediction {
    frame: PredictionFrame,
    poses: Vec<Pose>,
}

impl BlockPrediction {
    fn person_centric(poses: Vec<Pose>) -> Self {
        BlockPrediction {
            frame: PredictionFrame::PersonCentric,
            poses,
        }
    }
}

fn predict_whole(loaded: &Loaded, seq: &SequenceData) -> anyhow::Result<BlockPrediction> {
    Ok(BlockPrediction::person_centric(match loaded {
        Loaded::Baseline(m) => m.predict(seq)?,
        // these stream block by block in `eval_method`, never whole
        Loaded::External(_) | Loaded::Model(_) | Loaded::Deconv(_) => {
            bail!("internal: {} asked for whole", seq.meta.sequence)
        }
    }))
}

/// Frames per block when `eval` streams a sequence; `YOU2ME_BENCH_BLOCK_FRAMES` overrides it
/// (the tests check that the block size changes no output byte).
fn block_frames() -> usize {
    std::env::var("YOU2ME_BENCH_BLOCK_FRAMES")
        .ok()
        .and_then(|v| v.parse().ok())
        .filter(|&n| n > 0)
        .unwrap_or(you2me_core::format::DEFAULT_BLOCK_FRAMES)
}

/// The ground-truth shoulder widths of a sequence, from a pass over the file's released
/// wearer poses alone: the sequence-wide numbers scoring needs before its first frame.
fn shoulder_widths_of_file(
    path: &Path,
    capture: Capture,
) -> anyhow::Result<you2me_eval::ShoulderWidths> {
    let mut widths = you2me_eval::ShoulderWidths::default();
    you2me_core::format::stream_wearer_released::<anyhow::Error>(path, |_, pose, conf| {
        widths.push_frame(capture, pose, conf);
        Ok(())
    })?;
    Ok(widths)
}

/// The clean protocol's fallback pose of each capture among `captures`: the mean
/// person-centric wearer pose of the split's training sequences in the data (a capture with
/// none has no fallback; a missing prediction there is then an error).
fn fallback_poses(
    data: &Path,
    manifest: &Manifest,
    split: &Split,
    captures: &[Capture],
) -> anyhow::Result<std::collections::BTreeMap<Capture, Pose>> {
    let mut out = std::collections::BTreeMap::new();
    for &capture in captures {
        let mut mean = you2me_eval::FallbackPose::new(capture);
        for e in manifest
            .sequences
            .iter()
            .filter(|e| e.capture == capture && split.in_train(capture, &e.sequence))
        {
            you2me_core::format::stream_wearer_released::<anyhow::Error>(
                &data.join(&e.file),
                |_, pose, conf| {
                    mean.push_released(pose, conf);
                    Ok(())
                },
            )?;
        }
        if let Some(pose) = mean.finish() {
            out.insert(capture, pose);
        }
    }
    Ok(out)
}

/// What scoring and the figures need of a block of frames: the wearer's poses and how much of
/// the interactee OpenPose saw. A block waits in this form while a stepper that looks ahead
/// has not answered it, without the method's inputs (homographies, keypoints, scene).
struct Truth {
    first_frame: usize,
    wearer_released: Vec<Pose>,
    wearer_confidence: Option<Vec<Vec<f64>>>,
    wearer_pc: Vec<Pose>,
    /// The share of the interactee's keypoints detected, per frame.
    visible: Vec<f64>,
}

impl Truth {
    /// The block's truth; the figures' inputs (person-centric poses, visibility) only when
    /// `figures` are drawn for this sequence.
    fn of(block: SequenceData, figures: bool) -> Truth {
        Truth {
            first_frame: block.first_frame,
            visible: if figures {
                block
                    .keypoints
                    .iter()
                    .map(|k| k.visible_fraction())
                    .collect()
            } else {
                Vec::new()
            },
            wearer_released: block.wearer_released,
            wearer_confidence: block.wearer_confidence,
            wearer_pc: if figures { block.wearer_pc } else { Vec::new() },
        }
    }

    fn frames(&self) -> usize {
        self.wearer_released.len()
    }

    /// The first `n` frames as a block of their own; `self` keeps the rest.
    fn split_front(&mut self, n: usize) -> Truth {
        let n = n.min(self.frames());
        let rest = Truth {
            first_frame: self.first_frame + n,
            wearer_released: self.wearer_released.split_off(n),
            wearer_confidence: self
                .wearer_confidence
                .as_mut()
                .map(|c| c.split_off(n.min(c.len()))),
            wearer_pc: self.wearer_pc.split_off(n.min(self.wearer_pc.len())),
            visible: self.visible.split_off(n.min(self.visible.len())),
        };
        std::mem::replace(self, rest)
    }
}

/// Scores one sequence under every protocol as its predictions arrive, block by block, and
/// gathers the report's figure data when asked to.
struct SequenceEval {
    sequence: String,
    scorers: Vec<you2me_eval::SequenceScorer>,
    figures: Option<FigureData>,
}

impl SequenceEval {
    fn new(
        meta: &SequenceMeta,
        protocols: &[Protocol],
        widths: &you2me_eval::ShoulderWidths,
        fallback: Option<&Pose>,
        spills: &[std::sync::Arc<you2me_eval::ErrorSpill>],
        figures: Option<&str>,
    ) -> anyhow::Result<Self> {
        let scorers = protocols
            .iter()
            .zip(spills)
            .map(|(p, spill)| {
                you2me_eval::SequenceScorer::new(
                    meta.capture,
                    &meta.sequence,
                    meta.activity,
                    *p,
                    widths,
                    fallback.map(Vec::as_slice),
                    Some(spill.clone()),
                )
            })
            .collect::<Result<_, _>>()?;
        Ok(SequenceEval {
            sequence: meta.sequence.clone(),
            scorers,
            figures: figures.map(|method| FigureData::new(meta, method)),
        })
    }

    /// One block of the sequence with its predictions.
    fn push(&mut self, block: &Truth, prediction: BlockPrediction) -> anyhow::Result<()> {
        let BlockPrediction { frame, poses } = prediction;
        if poses.len() != block.frames() {
            bail!(
                "{}: the method predicted {} frames for {} (frames {}..)",
                self.sequence,
                poses.len(),
                block.frames(),
                block.first_frame + 1
            );
        }
        for s in &mut self.scorers {
            s.push(
                &block.wearer_released,
                block.wearer_confidence.as_deref(),
                &poses,
                frame,
            )?;
        }
        match (&mut self.figures, frame) {
            (Some(f), PredictionFrame::PersonCentric) => f.push(block, &poses),
            // predictions in capture coordinates have no person-centric view to draw
            (figures, PredictionFrame::Capture) => *figures = None,
            (None, PredictionFrame::PersonCentric) => {}
        }
        Ok(())
    }

    /// Poses of the oldest frames not scored yet, as a stepper hands them out, scored against
    /// the blocks `waiting` for them (a block answered in part keeps its other frames).
    fn push_answers(
        &mut self,
        waiting: &mut std::collections::VecDeque<Truth>,
        mut poses: Vec<Pose>,
    ) -> anyhow::Result<()> {
        loop {
            let Some(front) = waiting.front_mut() else {
                if poses.is_empty() {
                    return Ok(());
                }
                bail!(
                    "{}: the method predicted {} poses more than the sequence has frames",
                    self.sequence,
                    poses.len()
                );
            };
            let n = poses.len().min(front.frames());
            if n == 0 && front.frames() > 0 {
                return Ok(());
            }
            let now: Vec<Pose> = poses.drain(..n).collect();
            if n == front.frames() {
                let Some(block) = waiting.pop_front() else {
                    return Ok(());
                };
                self.push(&block, BlockPrediction::person_centric(now))?;
            } else {
                let answered = front.split_front(n);
                self.push(&answered, BlockPrediction::person_centric(now))?;
            }
        }
    }

    fn finish(
        self,
        scored: &mut [Vec<you2me_eval::ScoredSequence>],
        extras: &mut you2me_reports::Extras,
    ) -> anyhow::Result<()> {
        for (s, out) in self.scorers.into_iter().zip(scored.iter_mut()) {
            out.push(s.finish()?);
        }
        if let Some(f) = self.figures {
            f.finish(extras);
        }
        Ok(())
    }
}

fn results_name(method: &str, ot: &str) -> String {
    if ot == "openpose" {
        method.to_string()
    } else {
        format!("{method}@ot-{ot}")
    }
}

pub struct EvalRequest<'a> {
    pub data: &'a Path,
    pub method: &'a str,
    pub model: Option<PathBuf>,
    pub predictions: Option<PathBuf>,
    /// Each protocol with the results folder it writes to; predictions are made once.
    pub protocols: Vec<(Protocol, PathBuf)>,
    pub split: &'a str,
    pub sequences: Option<Vec<String>>,
    pub ot_source: &'a str,
    /// The coordinates of `external` predictions.
    pub prediction_frame: PredictionFrame,
    pub bootstrap: u32,
    pub seed: u64,
}

pub fn eval_method(r: &EvalRequest<'_>) -> anyhow::Result<Vec<PathBuf>> {
    let manifest = read_manifest(r.data)?;
    let split = resolve_split(r.split, &manifest)?;
    let pick = |c: Capture, s: &str| match &r.sequences {
        Some(list) => list.iter().any(|x| x == s),
        None => split.in_test(c, s),
    };
    if let Some(list) = &r.sequences {
        for s in list {
            if !manifest.sequences.iter().any(|e| &e.sequence == s) {
                bail!(
                    "--sequences: {s} is not in {}",
                    r.data.join("manifest.json").display()
                );
            }
        }
    }
    let test: Vec<&you2me_core::manifest::ManifestEntry> = manifest
        .sequences
        .iter()
        .filter(|e| pick(e.capture, &e.sequence))
        .collect();
    if test.is_empty() {
        bail!(
            "no test sequence of split {} in {}",
            split.name,
            r.data.display()
        );
    }
    let model_dir = r
        .model
        .clone()
        .unwrap_or_else(|| r.data.join("models").join(r.method));
    let loaded = if r.method == "external" {
        let dir = r
            .predictions
            .clone()
            .ok_or_else(|| anyhow!("--method external needs --predictions PRED_DIR"))?;
        Loaded::External(dir)
    } else {
        if !model_dir.join("model.json").exists() {
            bail!(
                "{}: no trained model; run `you2me-bench train --data {} --method {}{}` first",
                model_dir.display(),
                r.data.display(),
                r.method,
                if r.model.is_some() {
                    format!(" --out {}", model_dir.display())
                } else {
                    String::new()
                }
            );
        }
        if you2me_model::METHODS.contains(&r.method) {
            Loaded::Model(you2me_model::load(&model_dir)?)
        } else if r.method == "deconvnet" {
            Loaded::Deconv(you2me_deconvnet::load(&model_dir)?)
        } else {
            Loaded::Baseline(you2me_baselines::load_baseline(&model_dir)?)
        }
    };
    if r.ot_source != "openpose" && !matches!(loaded, Loaded::Model(_)) {
        bail!(
            "--ot-source applies to the You2Me methods (ours*), not to {}",
            r.method
        );
    }
    // One sequence at a time, and within it one block of frames at a time for the methods
    // with a stepper (every method here): a pass over the wearer's poses for the
    // sequence-wide scales, then blocks read, predicted and scored in order, the per-frame
    // errors parked in a temporary file. A stepper may answer late (MotionGraph looks ahead,
    // DeconvNet predicts chunks of frames), so the blocks it has not answered wait. Memory
    // holds a block or two, not the sequence. DeconvNet's frames come from a second reader
    // of the file, a few frames ahead. External predictions are read block by block too (one
    // file per frame).
    let pb = progress_bar(test.len() as u64, "eval");
    let mut scored: Vec<Vec<you2me_eval::ScoredSequence>> =
        r.protocols.iter().map(|_| Vec::new()).collect();
    let spills = r
        .protocols
        .iter()
        .map(|_| you2me_eval::ErrorSpill::new())
        .collect::<Result<Vec<_>, _>>()
        .context("cannot create a temporary file for the per-frame errors")?;
    let mut extras = you2me_reports::Extras::default();
    let mut partner: Option<SequenceData> = None;
    let fallback = if r.protocols.iter().any(|(p, _)| *p == Protocol::Clean) {
        let mut captures: Vec<Capture> = test.iter().map(|e| e.capture).collect();
        captures.sort();
        captures.dedup();
        fallback_poses(r.data, &manifest, &split, &captures)?
    } else {
        Default::default()
    };
    for e in &test {
        pb.set_message(e.sequence.clone());
        let path = r.data.join(&e.file);
        let meta = you2me_core::format::read_meta(&path)?;
        if r.ot_source == "random" {
            let p = random_partner(&meta, &test)?;
            if partner
                .as_ref()
                .is_none_or(|d| d.meta.capture != p.capture || d.meta.sequence != p.sequence)
            {
                partner = Some(load_sequence(&r.data.join(&p.file))?);
            }
        }
        // the report's figures show the first test sequence (by manifest order) of each capture
        let figures =
            (!extras.series.iter().any(|x| x.capture == meta.capture)).then_some(r.method);
        let protocols: Vec<Protocol> = r.protocols.iter().map(|(p, _)| *p).collect();
        let mut stepper: Option<Box<dyn you2me_baselines::FrameStepper + '_>> = match &loaded {
            Loaded::Baseline(m) => m.stepper(meta.capture)?,
            Loaded::Model(m) => Some(Box::new(m.stepper_with(
                meta.capture,
                ot_source(m, r.ot_source, &meta, partner.as_ref())?,
            )?)),
            Loaded::Deconv(m) => Some(Box::new(
                m.stepper(meta.capture, you2me_core::format::ImageStream::open(&path)?)?,
            )),
            Loaded::External(_) => None,
        };
        let external = match &loaded {
            Loaded::External(dir) => Some(dir),
            _ => None,
        };
        let fallback = fallback.get(&meta.capture);
        let seq_eval = if stepper.is_some() || external.is_some() {
            let widths = shoulder_widths_of_file(&path, meta.capture)?;
            let mut seq_eval =
                SequenceEval::new(&meta, &protocols, &widths, fallback, &spills, figures)?;
            // The blocks read whose frames a stepper that looks ahead has not answered yet.
            let mut waiting = std::collections::VecDeque::new();
            you2me_core::format::stream_sequence::<anyhow::Error>(
                &path,
                block_frames(),
                |block| match (stepper.as_mut(), external) {
                    (Some(stepper), _) => {
                        let poses = stepper.step(&block)?;
                        waiting.push_back(Truth::of(block, seq_eval.figures.is_some()));
                        seq_eval.push_answers(&mut waiting, poses)
                    }
                    (None, Some(dir)) => {
                        let prediction = BlockPrediction {
                            frame: r.prediction_frame,
                            poses: you2me_baselines::read_external_block(dir, &block)?,
                        };
                        seq_eval.push(&Truth::of(block, seq_eval.figures.is_some()), prediction)
                    }
                    (None, None) => bail!(
                        "internal: {} has neither a stepper nor external predictions",
                        r.method
                    ),
                },
            )?;
            if let Some(stepper) = stepper.as_mut() {
                let rest = stepper.finish()?;
                seq_eval.push_answers(&mut waiting, rest)?;
                if let Some(b) = waiting.front() {
                    bail!(
                        "{}: {} predicted no pose for frames {}..{}",
                        meta.sequence,
                        r.method,
                        b.first_frame + 1,
                        meta.frames
                    );
                }
            }
            if let Some(dir) = external {
                you2me_baselines::check_no_extra_prediction(
                    dir,
                    meta.capture,
                    &meta.sequence,
                    meta.frames as usize,
                )?;
            }
            seq_eval
        } else {
            let seq = load_sequence(&path)?;
            let mut widths = you2me_eval::ShoulderWidths::default();
            widths.push(
                seq.meta.capture,
                &seq.wearer_released,
                seq.wearer_confidence.as_deref(),
            );
            let mut seq_eval =
                SequenceEval::new(&meta, &protocols, &widths, fallback, &spills, figures)?;
            let prediction = predict_whole(&loaded, &seq)?;
            seq_eval.push(&Truth::of(seq, seq_eval.figures.is_some()), prediction)?;
            seq_eval
        };
        seq_eval.finish(&mut scored, &mut extras)?;
        pb.inc(1);
    }
    pb.finish_and_clear();
    let card: Option<serde_json::Value> = if r.method == "external" {
        None
    } else {
        Some(serde_json::from_str(&std::fs::read_to_string(
            model_dir.join("model.json"),
        )?)?)
    };
    let mut dirs = Vec::new();
    for ((protocol, out), scored) in r.protocols.iter().zip(scored) {
        let opts = EvalOptions {
            protocol: *protocol,
            bootstrap_resamples: r.bootstrap,
            seed: r.seed,
            split_name: split.label(),
            ..Default::default()
        };
        let mut evaluation = you2me_eval::summarise(r.method, scored, &opts)?;
        let prov = &mut evaluation.metrics.provenance;
        prov.data_hash = manifest.data_hash();
        if r.ot_source != "openpose" {
            prov.ot_source = Some(r.ot_source.to_string());
        }
        prov.model = card.clone();
        let dir = out.join(results_name(r.method, r.ot_source));
        evaluation.write(&dir)?;
        you2me_core::atomic::write_json(&dir.join("extras.json"), &extras)?;
        dirs.push(dir);
    }
    Ok(dirs)
}

/// Per-frame person-centric error (cm at 30 cm shoulders) and best/worst snapshots of one
/// test sequence, for the report's figures, gathered block by block.
struct FigureData {
    capture: Capture,
    sequence: String,
    method: String,
    err: Vec<f64>,
    visible: Vec<f64>,
    /// (frame index, error, truth, prediction) of the first lowest and the last highest error.
    best: Option<(usize, f64, Pose, Pose)>,
    worst: Option<(usize, f64, Pose, Pose)>,
}

impl FigureData {
    fn new(meta: &SequenceMeta, method: &str) -> Self {
        FigureData {
            capture: meta.capture,
            sequence: meta.sequence.clone(),
            method: method.to_string(),
            err: Vec::new(),
            visible: Vec::new(),
            best: None,
            worst: None,
        }
    }

    fn push(&mut self, block: &Truth, pc: &[Pose]) {
        for (i, (t, p)) in block.wearer_pc.iter().zip(pc).enumerate() {
            let d: Vec<f64> = t
                .iter()
                .zip(p)
                .map(|(a, b)| dist(*a, *b) * 30.0)
                .filter(|v| v.is_finite())
                .collect();
            let e = if d.is_empty() {
                f64::NAN
            } else {
                d.iter().sum::<f64>() / d.len() as f64
            };
            let f = block.first_frame + i;
            if e.is_finite() {
                if self.best.as_ref().is_none_or(|b| e < b.1) {
                    self.best = Some((f, e, t.clone(), p.clone()));
                }
                if self.worst.as_ref().is_none_or(|w| e >= w.1) {
                    self.worst = Some((f, e, t.clone(), p.clone()));
                }
            }
            self.err.push(e);
        }
        self.visible.extend(&block.visible);
    }

    fn finish(self, extras: &mut you2me_reports::Extras) {
        for (label, pick) in [("best", self.best), ("worst", self.worst)] {
            if let Some((f, _, truth, pred)) = pick {
                extras.snapshots.push(you2me_reports::Snapshot {
                    capture: self.capture,
                    sequence: self.sequence.clone(),
                    frame: f as u32 + 1,
                    joint_set: self.capture.joint_set(),
                    truth,
                    predictions: vec![(self.method.clone(), pred)],
                    label: format!("{label} frame of {}", self.method),
                });
            }
        }
        extras.series.push(you2me_reports::SeriesData {
            capture: self.capture,
            sequence: self.sequence,
            per_method_error_cm: vec![(self.method, self.err)],
            interactee_visible: self.visible,
        });
    }
}

pub fn eval(a: EvalArgs) -> CmdResult {
    check_method(&a.method)?;
    let protocol = Protocol::parse(&a.protocol)
        .ok_or_else(|| Failure::Usage(format!("--protocol {:?}: you2me or clean", a.protocol)))?;
    if !["openpose", "gt3d", "still", "zero", "random"].contains(&a.ot_source.as_str()) {
        return Err(Failure::Usage(format!(
            "--ot-source {:?}: openpose, gt3d, still, zero or random",
            a.ot_source
        )));
    }
    let prediction_frame = PredictionFrame::parse(&a.prediction_frame).ok_or_else(|| {
        Failure::Usage(format!(
            "--prediction-frame {:?}: capture or person-centric",
            a.prediction_frame
        ))
    })?;
    if a.method != "external" && a.prediction_frame != PredictionFrame::Capture.name() {
        return Err(Failure::Usage("--prediction-frame applies to --method external (every other method predicts person-centric poses)".into()));
    }
    let sequences = a.sequences.as_ref().map(|s| {
        s.split(',')
            .map(|x| x.trim().to_string())
            .filter(|x| !x.is_empty())
            .collect()
    });
    let dir = eval_method(&EvalRequest {
        data: &a.data,
        method: &a.method,
        model: a.model.clone(),
        predictions: a.predictions.clone(),
        protocols: vec![(protocol, a.out.clone())],
        split: &a.split,
        sequences,
        ot_source: &a.ot_source,
        prediction_frame,
        bootstrap: a.bootstrap,
        seed: a.seed,
    })?;
    let dir = &dir[0];
    let m = you2me_eval::load_metrics(dir.join("metrics.json"))?;
    for (cap, cm) in &m.captures {
        if let Some(o) = &cm.overall {
            println!(
                "{} {} [{}]: upper {:.1} cm, lower {:.1} cm, all {:.1} cm ({} frames)",
                m.method, cap, m.protocol, o.upper_cm, o.lower_cm, o.all_cm, o.frames
            );
        }
    }
    println!("results -> {}", dir.display());
    Ok(())
}

pub fn report(a: ReportArgs) -> CmdResult {
    for d in &a.results {
        if !d.is_dir() {
            return Err(Failure::Run(anyhow!(
                "{}: no results folder; run `you2me-bench eval` first",
                d.display()
            )));
        }
    }
    let metrics = you2me_reports::load_results(&a.results)?;
    let extras = you2me_reports::load_extras(&a.results)?;
    let path = you2me_reports::write_report(&metrics, &extras, &a.out)?;
    println!("report -> {}", path.display());
    Ok(())
}

pub fn compare(a: CompareArgs) -> CmdResult {
    if a.bootstrap == 0 {
        return Err(Failure::Usage(
            "compare: --bootstrap must be at least 1".into(),
        ));
    }
    let c = you2me_reports::compare_runs(
        &a.a,
        &a.b,
        &you2me_reports::Control {
            a: a.control_a.clone(),
            b: a.control_b.clone(),
        },
        a.by_activity,
        a.bootstrap,
        a.seed,
    )?;
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&c).map_err(|e| Failure::Run(e.into()))?
        );
    } else {
        print!("{}", c.to_markdown());
    }
    Ok(())
}

pub fn demo(a: DemoArgs) -> CmdResult {
    let t0 = std::time::Instant::now();
    let release = a.out.join("release");
    let data = a.out.join("data");
    let results = a.out.join("results");
    let report_dir = a.out.join("report");
    eprintln!("[1/5] synth -> {}", release.display());
    let cfg = you2me_synth::SynthConfig {
        seed: a.seed,
        sequences_per_activity: 2,
        frames: 300,
        ..Default::default()
    };
    run_synth(&release, &cfg)?;
    eprintln!("[2/5] ingest -> {}", data.display());
    ingest_tree(&release, &data, &you2me_ingest::IngestOptions::default())?;
    let methods: Vec<&str> = BASELINES
        .iter()
        .copied()
        .chain(["deconvnet"])
        .chain(you2me_model::METHODS.iter().copied())
        .collect();
    eprintln!("[3/5] train {} methods (small configs)", methods.len());
    for m in &methods {
        let out = data.join("models").join(m);
        if out.join("model.json").exists() {
            continue; // resume: finished models are kept
        }
        let config = if you2me_model::METHODS.contains(m) {
            Some(serde_json::json!({"preset": "small"}))
        } else if *m == "deconvnet" {
            // the small preset at 32 px trains in about a minute on 2 cores
            Some(serde_json::json!({"preset": "small", "input_size": 32, "epochs": 3}))
        } else {
            None
        };
        train_method(&data, m, "alternating", config, &out, a.seed)?;
    }
    eprintln!("[4/5] eval");
    let mut runs: Vec<(&str, &str)> = methods.iter().map(|m| (*m, "openpose")).collect();
    runs.extend(["still", "zero", "random"].map(|o| ("ours", o)));
    let protocols: Vec<(Protocol, PathBuf)> = [Protocol::You2Me, Protocol::Clean]
        .into_iter()
        .map(|p| (p, results.join(p.name())))
        .collect();
    for (m, ot) in &runs {
        eval_method(&EvalRequest {
            data: &data,
            method: m,
            model: None,
            predictions: None,
            protocols: protocols.clone(),
            split: "alternating",
            sequences: None,
            ot_source: ot,
            prediction_frame: PredictionFrame::Capture,
            bootstrap: 1000,
            seed: a.seed,
        })?;
    }
    eprintln!("[5/5] report");
    let dirs = vec![results.join("you2me"), results.join("clean")];
    let metrics = you2me_reports::load_results(&dirs)?;
    let extras = you2me_reports::load_extras(&dirs)?;
    let path = you2me_reports::write_report(&metrics, &extras, &report_dir)?;
    eprintln!("demo finished in {:.0} s", t0.elapsed().as_secs_f64());
    println!("{}", path.display());
    Ok(())
}
