//! Training a method on a split of a data folder.

use crate::data::{load_selected, read_manifest, resolve_split};
use crate::error::{fail, RunError};
use crate::folder::ModelFolder;
use std::path::Path;
use you2me_core::MethodId;

/// What a training run did.
#[derive(Debug, Clone)]
pub struct TrainSummary {
    /// Training sequences used.
    pub sequences: usize,
    /// The split's name.
    pub split: String,
    /// Wall-clock seconds from the training sequences loaded to the model folder written.
    pub seconds: f64,
}

/// Train `method` on the training sequences of `split` in the data folder `data` and write
/// its model folder `out` (with `timing.json` beside the card). `config`: the method's JSON
/// configuration (`None`: its defaults).
pub fn train_method(
    data: &Path,
    method: MethodId,
    split: &str,
    config: Option<serde_json::Value>,
    out: &Path,
    seed: u64,
) -> Result<TrainSummary, RunError> {
    let manifest = read_manifest(data)?;
    let split = resolve_split(split, &manifest)?;
    let train = load_selected(data, &manifest, |c, s| split.in_train(c, s))?;
    if train.is_empty() {
        fail!(
            "split {} has no training sequence in {}",
            split.name,
            data.display()
        );
    }
    let t0 = std::time::Instant::now();
    let sequences = train.len();
    let card = crate::registry::train(method, data, &manifest, train, config.as_ref(), seed, out)?;
    ModelFolder::new(out).write_timing(card.training_seconds)?;
    Ok(TrainSummary {
        sequences,
        split: split.name,
        seconds: t0.elapsed().as_secs_f64(),
    })
}
