//! The data folder: its manifest, the sequences a split picks, and splits by name.

use crate::error::{fail, RunError};
use crate::progress::progress_bar;
use std::path::Path;
use you2me_core::format::{load_sequence, SequenceData};
use you2me_core::manifest::Manifest;
use you2me_core::{Activity, Capture};
use you2me_eval::Split;

/// The manifest of an ingested data folder.
pub fn read_manifest(data: &Path) -> Result<Manifest, RunError> {
    let p = data.join("manifest.json");
    if !p.exists() {
        fail!(
            "{}: no manifest; run `you2me-bench ingest RELEASE_ROOT --out {}` first",
            p.display(),
            data.display()
        );
    }
    Ok(Manifest::read(&p)?)
}

/// The sequences of the manifest that `pick(capture, name)` accepts, loaded whole.
pub(crate) fn load_selected(
    data: &Path,
    manifest: &Manifest,
    pick: impl Fn(Capture, &str) -> bool,
) -> Result<Vec<SequenceData>, RunError> {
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

/// `auto`: the unofficial split of public derivatives when the data are the real release
/// (every sequence is listed in it), otherwise `alternating`.
/// `alternating`: within each capture and activity, sequences sorted by name go to train and
/// test in turn (first to train). Other names: the eval crate's built-in splits or a TOML file.
pub fn resolve_split(name: &str, manifest: &Manifest) -> Result<Split, RunError> {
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
        return Ok(alternating(manifest));
    }
    if let Some(s) = you2me_eval::builtin_split(name) {
        return Ok(s);
    }
    let p = Path::new(name);
    if p.exists() {
        return Ok(you2me_eval::load_split(p)?);
    }
    fail!(
        "unknown split {name:?}: use auto, alternating, {}, or a TOML file",
        you2me_eval::BUILTIN_SPLITS.join(", ")
    )
}

fn alternating(manifest: &Manifest) -> Split {
    let mut train = Vec::new();
    let mut test = Vec::new();
    for capture in Capture::ALL {
        for activity in Activity::ALL {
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
    Split {
        name: "alternating".into(),
        train,
        test,
        official: false,
        everything: false,
    }
}
