//! What eval needs besides a method's predictions: sequence-wide scales, the clean protocol's
//! fallback poses, the o_t source of the You2Me methods, and the block size.

use crate::error::{fail, RunError};
use std::collections::BTreeMap;
use std::path::Path;
use you2me_core::format::{SequenceData, SequenceMeta};
use you2me_core::manifest::{Manifest, ManifestEntry};
use you2me_core::{Capture, PersonCentricPose};
use you2me_eval::{FallbackPose, ShoulderWidths, Split};

/// Frames per block when eval streams a sequence; `YOU2ME_BENCH_BLOCK_FRAMES` overrides it
/// (the tests check that the block size changes no output byte).
pub(crate) fn block_frames() -> usize {
    std::env::var("YOU2ME_BENCH_BLOCK_FRAMES")
        .ok()
        .and_then(|v| v.parse().ok())
        .filter(|&n| n > 0)
        .unwrap_or(you2me_core::format::DEFAULT_BLOCK_FRAMES)
}

/// The ground-truth shoulder widths of a sequence, from a pass over the file's released
/// wearer poses alone: the sequence-wide numbers scoring needs before its first frame.
pub(crate) fn shoulder_widths_of_file(
    path: &Path,
    capture: Capture,
) -> Result<ShoulderWidths, RunError> {
    let mut widths = ShoulderWidths::default();
    you2me_core::format::stream_wearer_released::<RunError>(path, |_, pose, conf| {
        widths.push_frame(capture, pose, conf);
        Ok(())
    })?;
    Ok(widths)
}

/// The clean protocol's fallback pose of each capture among `captures`: the mean
/// person-centric wearer pose of the split's training sequences in the data (a capture with
/// none has no fallback; a missing prediction there is then an error).
pub(crate) fn fallback_poses(
    data: &Path,
    manifest: &Manifest,
    split: &Split,
    captures: &[Capture],
) -> Result<BTreeMap<Capture, PersonCentricPose>, RunError> {
    let mut out = BTreeMap::new();
    for &capture in captures {
        let mut mean = FallbackPose::new(capture);
        for e in manifest
            .sequences
            .iter()
            .filter(|e| e.capture == capture && split.in_train(capture, &e.sequence))
        {
            you2me_core::format::stream_wearer_released::<RunError>(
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

/// The `--ot-source random` partner of `seq`: another sequence of another activity of the same
/// capture among `pool` (the test sequences), first by name.
pub(crate) fn random_partner<'m>(
    meta: &SequenceMeta,
    pool: &[&'m ManifestEntry],
) -> Result<&'m ManifestEntry, RunError> {
    let partner = pool
        .iter()
        .filter(|e| e.capture == meta.capture && e.activity != meta.activity)
        .min_by(|a, b| a.sequence.cmp(&b.sequence))
        .copied();
    match partner {
        Some(p) => Ok(p),
        None => fail!(
            "--ot-source random: no sequence of another activity for {}",
            meta.sequence
        ),
    }
}

/// The o_t source named `name` (one of [`crate::OT_SOURCES`]) for one sequence of `model`.
pub(crate) fn ot_source(
    model: &you2me_model::You2MeModel,
    name: &str,
    meta: &SequenceMeta,
    partner: Option<&SequenceData>,
) -> Result<you2me_model::OtSource, RunError> {
    use you2me_model::OtSource;
    Ok(match name {
        "openpose" => OtSource::OpenPose,
        "gt3d" => OtSource::GroundTruth3d,
        "still" => OtSource::Still,
        "zero" => OtSource::Zero,
        "random" => {
            let Some(other) = partner else {
                fail!(
                    "--ot-source random: no partner sequence for {}",
                    meta.sequence
                );
            };
            OtSource::Random {
                rows: model.random_ot_rows(meta.capture, other)?,
            }
        }
        other => fail!("unknown --ot-source {other:?}"),
    })
}
