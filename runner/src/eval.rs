//! The eval runner: one method over the test sequences of a data folder, scored under one or
//! more protocols ([`evaluate_method`]), and written as results folders (`metrics.json`,
//! per-frame errors, figure data: [`MethodResults::write`]).

use crate::data::{read_manifest, resolve_split};
use crate::error::{fail, RunError};
use crate::folder::ModelFolder;
use crate::inputs::{
    block_frames, fallback_poses, ot_source, random_partner, shoulder_widths_of_file,
};
use crate::progress::progress_bar;
use crate::registry::Trained;
use crate::scoring::{McapOut, SequenceEval};
use crate::truth::Truth;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use you2me_baselines::ExternalPredictions;
use you2me_core::format::{load_sequence, SequenceData};
use you2me_core::manifest::{Manifest, ManifestEntry};
use you2me_core::{Capture, Family, MethodId};
use you2me_eval::{EvalOptions, PredictionFrame, Protocol, ScoredSequence, Split};
use you2me_eval::{Evaluation, PredictedPoses};

/// The o_t sources the You2Me methods can be evaluated with (paper Table 3); `openpose` is the
/// default.
pub const OT_SOURCES: [&str; 5] = ["openpose", "gt3d", "still", "zero", "random"];

/// The results folder name of a method run with an o_t source.
pub fn results_name(method: &str, ot: &str) -> String {
    if ot == "openpose" {
        method.to_string()
    } else {
        format!("{method}@ot-{ot}")
    }
}

/// One eval run.
pub struct EvalRequest<'a> {
    pub data: &'a Path,
    pub method: MethodId,
    /// The model folder (default `DATA/models/METHOD`).
    pub model: Option<PathBuf>,
    /// The predictions of `external`.
    pub predictions: Option<ExternalPredictions>,
    /// The protocols to score under; predictions are made once.
    pub protocols: Vec<Protocol>,
    pub split: &'a str,
    /// Score these sequences instead of the split's test sequences.
    pub sequences: Option<Vec<String>>,
    /// One of [`OT_SOURCES`].
    pub ot_source: &'a str,
    /// The coordinates of `external` predictions.
    pub prediction_frame: PredictionFrame,
    pub bootstrap: u32,
    pub seed: u64,
    /// Also write one predictions MCAP per sequence here (`<capture>/<sequence>.mcap`: truth and
    /// prediction skeletons, the frames, the per-frame errors of every protocol).
    pub write_mcap: Option<PathBuf>,
    /// The name results are written and reported under (default: the method's name, with
    /// `@ot-SOURCE` for a non-default o_t source): an experiment's variant of a method.
    pub label: Option<String>,
}

/// One method scored under one protocol: what a results folder holds.
pub struct MethodResults {
    pub protocol: Protocol,
    /// The results folder's name (`METHOD[@ot-SOURCE]`, or the request's label).
    pub name: String,
    pub evaluation: Evaluation,
    /// The report's figure data.
    pub extras: you2me_reports::Extras,
}

impl MethodResults {
    /// Write the results folder `parent/NAME` (`metrics.json`, `errors.parquet`,
    /// `extras.json`, each through a temporary file) and return it.
    pub fn write(&self, parent: &Path) -> Result<PathBuf, RunError> {
        let dir = parent.join(&self.name);
        self.evaluation.write(&dir)?;
        you2me_core::atomic::write_json(&dir.join("extras.json"), &self.extras)?;
        Ok(dir)
    }
}

/// Run `r.method` over the test sequences and score it under each of `r.protocols`, in that
/// order; nothing is written.
pub fn evaluate_method(r: &EvalRequest<'_>) -> Result<Vec<MethodResults>, RunError> {
    let manifest = read_manifest(r.data)?;
    // in memory, a name the data folder does not have is a typo, not a sequence to skip
    if let Some(ExternalPredictions::InMemory(map)) = &r.predictions {
        if let Some(unknown) = map
            .keys()
            .find(|k| !manifest.sequences.iter().any(|e| &e.sequence == *k))
        {
            fail!(
                "predictions[{unknown:?}]: no such sequence in {}",
                r.data.join("manifest.json").display()
            );
        }
    }
    let split = resolve_split(r.split, &manifest)?;
    let test = test_sequences(r, &manifest, &split)?;
    let folder = ModelFolder::new(
        r.model
            .clone()
            .unwrap_or_else(|| r.data.join("models").join(r.method.name())),
    );
    let trained = load_trained(r, &folder)?;
    if r.ot_source != "openpose" && !matches!(trained, Trained::Model(_)) {
        fail!(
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
    let mut scored: Vec<Vec<ScoredSequence>> = r.protocols.iter().map(|_| Vec::new()).collect();
    let spills = r
        .protocols
        .iter()
        .map(|_| you2me_eval::ErrorSpill::new())
        .collect::<Result<Vec<_>, _>>()
        .map_err(RunError::Spill)?;
    let mut extras = you2me_reports::Extras::default();
    let mut partner: Option<SequenceData> = None;
    let fallback = if r.protocols.contains(&Protocol::Clean) {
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
            (!extras.series.iter().any(|x| x.capture == meta.capture)).then_some(r.method.name());
        let sequence = SequenceRun {
            request: r,
            trained: &trained,
            path: &path,
            meta: &meta,
            partner: partner.as_ref(),
            protocols: &r.protocols,
            fallback: fallback.get(&meta.capture),
            spills: &spills,
            figures,
        };
        sequence.run()?.finish(&mut scored, &mut extras)?;
        pb.inc(1);
    }
    pb.finish_and_clear();
    summarise_results(r, &manifest, &split, &folder, scored, &extras)
}

/// The sequences to score: the listed ones, or the split's test sequences.
fn test_sequences<'m>(
    r: &EvalRequest<'_>,
    manifest: &'m Manifest,
    split: &Split,
) -> Result<Vec<&'m ManifestEntry>, RunError> {
    if let Some(list) = &r.sequences {
        for s in list {
            if !manifest.sequences.iter().any(|e| &e.sequence == s) {
                fail!(
                    "--sequences: {s} is not in {}",
                    r.data.join("manifest.json").display()
                );
            }
        }
    }
    let pick = |c: Capture, s: &str| match &r.sequences {
        Some(list) => list.iter().any(|x| x == s),
        None => split.in_test(c, s),
    };
    let test: Vec<&ManifestEntry> = manifest
        .sequences
        .iter()
        .filter(|e| pick(e.capture, &e.sequence))
        .collect();
    if test.is_empty() {
        fail!(
            "no test sequence of split {} in {}",
            split.name,
            r.data.display()
        );
    }
    Ok(test)
}

/// The method of the request, loaded from its model folder (or its predictions folder).
fn load_trained(r: &EvalRequest<'_>, folder: &ModelFolder) -> Result<Trained, RunError> {
    if r.method.family() == Family::External {
        if r.predictions.is_none() {
            fail!("--method external needs --predictions PRED_DIR");
        }
        return Ok(Trained::External);
    }
    let model_dir = folder.dir();
    if !folder.is_complete() {
        fail!(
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
    crate::registry::load(r.method, model_dir)
}

/// One test sequence of an eval run.
struct SequenceRun<'a> {
    request: &'a EvalRequest<'a>,
    trained: &'a Trained,
    path: &'a Path,
    meta: &'a you2me_core::format::SequenceMeta,
    partner: Option<&'a SequenceData>,
    protocols: &'a [Protocol],
    fallback: Option<&'a you2me_core::PersonCentricPose>,
    spills: &'a [std::sync::Arc<you2me_eval::ErrorSpill>],
    figures: Option<&'a str>,
}

impl SequenceRun<'_> {
    /// Predict and score the sequence.
    fn run(&self) -> Result<SequenceEval, RunError> {
        let (r, meta) = (self.request, self.meta);
        let mut stepper: Option<Box<dyn you2me_baselines::FrameStepper + '_>> = match self.trained {
            Trained::Baseline(m) => m.stepper(meta.capture)?,
            Trained::Model(m) => Some(Box::new(
                m.stepper_with(meta.capture, ot_source(m, r.ot_source, meta, self.partner)?)?,
            )),
            Trained::Deconv(m) => Some(Box::new(m.stepper(
                meta.capture,
                you2me_core::format::ImageStream::open(self.path)?,
            )?)),
            Trained::External => None,
        };
        let external = match self.trained {
            Trained::External => r.predictions.as_ref(),
            _ => None,
        };
        if stepper.is_none() && external.is_none() {
            return self.run_whole();
        }
        let widths = shoulder_widths_of_file(self.path, meta.capture)?;
        let mut seq_eval = SequenceEval::new(
            meta,
            self.protocols,
            &widths,
            self.fallback,
            self.spills,
            self.figures,
            self.predictions_file()?,
        )?;
        let keep_pc = seq_eval.mcap.is_some();
        // The blocks read whose frames a stepper that looks ahead has not answered yet.
        let mut waiting = VecDeque::new();
        you2me_core::format::stream_sequence::<RunError>(
            self.path,
            block_frames(),
            |block| match (stepper.as_mut(), external) {
                (Some(stepper), _) => {
                    let poses = stepper.step(&block)?;
                    waiting.push_back(Truth::of(block, seq_eval.figures.is_some(), keep_pc));
                    seq_eval.push_answers(&mut waiting, poses)
                }
                (None, Some(external)) => {
                    let prediction =
                        PredictedPoses::from_points(r.prediction_frame, external.block(&block)?);
                    seq_eval.push(
                        &Truth::of(block, seq_eval.figures.is_some(), keep_pc),
                        prediction,
                    )
                }
                (None, None) => fail!(
                    "internal: {} has neither a stepper nor external predictions",
                    r.method
                ),
            },
        )?;
        if let Some(stepper) = stepper.as_mut() {
            let rest = stepper.finish()?;
            seq_eval.push_answers(&mut waiting, rest)?;
            if let Some(b) = waiting.front() {
                fail!(
                    "{}: {} predicted no pose for frames {}..{}",
                    meta.sequence,
                    r.method,
                    b.first_frame + 1,
                    meta.frames
                );
            }
        }
        if let Some(external) = external {
            external.check_complete(meta.capture, &meta.sequence, meta.frames as usize)?;
        }
        Ok(seq_eval)
    }

    /// The predictions file of this sequence, when the request asks for them.
    fn predictions_file(&self) -> Result<Option<McapOut>, RunError> {
        let Some(dir) = &self.request.write_mcap else {
            return Ok(None);
        };
        let meta = self.meta;
        let path = dir
            .join(meta.capture.name())
            .join(format!("{}.mcap", meta.sequence));
        let protocols: Vec<&str> = self.protocols.iter().map(|p| p.name()).collect();
        let method = self
            .request
            .label
            .clone()
            .unwrap_or_else(|| self.request.method.name().to_string());
        let file = you2me_viewer::PredictionsMcap::create(&path, meta, &method, &protocols)?;
        let images = if meta.has_images {
            Some(you2me_core::format::ImageStream::open(self.path)?)
        } else {
            None
        };
        Ok(Some(McapOut { file, images }))
    }

    /// A method without a stepper predicts the whole sequence at once.
    fn run_whole(&self) -> Result<SequenceEval, RunError> {
        let Trained::Baseline(m) = self.trained else {
            // the others stream block by block in `run`, never whole
            fail!("internal: {} asked for whole", self.meta.sequence);
        };
        let seq = load_sequence(self.path)?;
        let mut widths = you2me_eval::ShoulderWidths::default();
        widths.push(
            seq.meta.capture,
            &seq.wearer_released,
            seq.wearer_confidence.as_deref(),
        );
        let mut seq_eval = SequenceEval::new(
            self.meta,
            self.protocols,
            &widths,
            self.fallback,
            self.spills,
            self.figures,
            self.predictions_file()?,
        )?;
        let keep_pc = seq_eval.mcap.is_some();
        let prediction = PredictedPoses::PersonCentric(m.predict(&seq)?);
        seq_eval.push(
            &Truth::of(seq, seq_eval.figures.is_some(), keep_pc),
            prediction,
        )?;
        Ok(seq_eval)
    }
}

/// Summarise the scored sequences of each protocol.
fn summarise_results(
    r: &EvalRequest<'_>,
    manifest: &Manifest,
    split: &Split,
    folder: &ModelFolder,
    scored: Vec<Vec<ScoredSequence>>,
    extras: &you2me_reports::Extras,
) -> Result<Vec<MethodResults>, RunError> {
    let card: Option<serde_json::Value> = if r.method.family() == Family::External {
        None
    } else {
        Some(folder.card_json()?)
    };
    let mut results = Vec::new();
    for (protocol, scored) in r.protocols.iter().zip(scored) {
        let opts = EvalOptions {
            protocol: *protocol,
            bootstrap_resamples: r.bootstrap,
            seed: r.seed,
            split_name: split.label(),
            ..Default::default()
        };
        let name = r
            .label
            .clone()
            .unwrap_or_else(|| results_name(r.method.name(), r.ot_source));
        let reported = r.label.as_deref().unwrap_or(r.method.name());
        let mut evaluation = you2me_eval::summarise(reported, scored, &opts)?;
        let prov = &mut evaluation.metrics.provenance;
        prov.data_hash = manifest.data_hash();
        if r.ot_source != "openpose" {
            prov.ot_source = Some(r.ot_source.to_string());
        }
        prov.model = card.clone();
        results.push(MethodResults {
            protocol: *protocol,
            name,
            evaluation,
            extras: extras.clone(),
        });
    }
    Ok(results)
}
