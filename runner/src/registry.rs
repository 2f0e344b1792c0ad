//! The registry: which crate trains, loads and runs each method. A new method gets its
//! [`MethodId`] in `you2me-core`, its crate, and one arm in each match below.

use crate::error::{fail, RunError};
use crate::progress::progress_bar;
use std::path::Path;
use you2me_baselines::ModelCard;
use you2me_core::format::SequenceData;
use you2me_core::manifest::Manifest;
use you2me_core::{Family, MethodId};

/// A trained method, loaded: what eval runs.
pub enum Trained {
    Baseline(Box<dyn you2me_baselines::Method>),
    Model(you2me_model::You2MeModel),
    /// The network; its stepper reads each sequence's frames as it predicts.
    Deconv(you2me_deconvnet::DeconvNet),
    /// Predictions of an outside implementation (the request's
    /// [`you2me_baselines::ExternalPredictions`]).
    External,
}

/// Load the model folder `dir` of `method` (trained by [`crate::train_method`]).
pub fn load(method: MethodId, dir: &Path) -> Result<Trained, RunError> {
    Ok(match method.family() {
        Family::Baseline => Trained::Baseline(you2me_baselines::load_baseline(dir)?),
        Family::You2Me => Trained::Model(you2me_model::load(dir)?),
        Family::DeconvNet => Trained::Deconv(you2me_deconvnet::load(dir)?),
        Family::External => fail!("`external` has no model folder; give --predictions"),
    })
}

/// Check the configuration of a network `method` without training it, so that an experiment
/// refuses a bad one before it generates data. The baselines check theirs when they train.
pub fn check_config(method: MethodId, config: Option<&serde_json::Value>) -> Result<(), String> {
    match method.family() {
        Family::You2Me => you2me_model::Config::from_json(method.name(), config)
            .map(|_| ())
            .map_err(|e| e.to_string()),
        Family::DeconvNet => you2me_deconvnet::Config::from_json(config)
            .map(|_| ())
            .map_err(|e| e.to_string()),
        Family::Baseline | Family::External => Ok(()),
    }
}

/// Train `method` on `train` (sequences of the data folder `data`, listed in `manifest`) and
/// write its model folder `out`; returns the model card. Progress goes to a bar on stderr.
pub(crate) fn train(
    method: MethodId,
    data: &Path,
    manifest: &Manifest,
    train: Vec<SequenceData>,
    config: Option<&serde_json::Value>,
    seed: u64,
    out: &Path,
) -> Result<ModelCard, RunError> {
    let name = method.name();
    let epochs = |pb: &indicatif::ProgressBar, epoch: usize, total: usize, loss: f64| {
        pb.set_length(total as u64);
        pb.set_position(epoch as u64);
        pb.set_message(format!("loss {loss:.3}"));
    };
    Ok(match method.family() {
        Family::Baseline => you2me_baselines::train_baseline(name, &train, config, seed, out)?,
        Family::You2Me => {
            let pb = progress_bar(0, name);
            let card = you2me_model::train(name, &train, config, seed, out, &|e, t, l| {
                epochs(&pb, e, t, l)
            });
            pb.finish_and_clear();
            card?
        }
        Family::DeconvNet => {
            let mut with_frames = Vec::with_capacity(train.len());
            for seq in train {
                let Some(e) = manifest.find(seq.meta.capture, &seq.meta.sequence) else {
                    fail!("{} vanished from the manifest", seq.meta.sequence);
                };
                let jpegs = you2me_core::format::load_images(&data.join(&e.file))?;
                with_frames.push((seq, jpegs));
            }
            let pb = progress_bar(0, name);
            let card = you2me_deconvnet::train(&with_frames, config, seed, out, &|e, t, l| {
                epochs(&pb, e, t, l)
            });
            pb.finish_and_clear();
            card?
        }
        Family::External => {
            fail!("`external` is not trained: give its predictions to eval with --predictions")
        }
    })
}
