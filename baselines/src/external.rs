//! `external`: predictions made elsewhere (e.g. by the original You2Me PyTorch code), read from
//! `PRED_DIR/<capture>/<sequence>/r{N}.txt`, N = 1..frames (INTERFACE.md). Each file is one
//! pose of 3J numbers separated by commas and/or white space, in the capture's released
//! convention or the person-centric frame (`eval --prediction-frame`), returned unchanged.
//! `NaN` marks a frame the method did not predict. The Panoptic folder may be called `panoptic` or,
//! as in the release, `cmu`.
//!
//! The same predictions can also be handed over in memory ([`ExternalPredictions::InMemory`],
//! what the Python package's `evaluate` does); they are then checked and scored exactly as if
//! they had been read from those files.

use crate::error::MethodError;
use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use you2me_core::format::SequenceData;
use you2me_core::sequence::validate_sequence_name;
use you2me_core::{Capture, Pose};

/// A pose file is a few hundred bytes; anything above this is not a prediction file.
pub const MAX_PREDICTION_FILE_BYTES: u64 = 1 << 20;

fn capture_dirs(capture: Capture) -> &'static [&'static str] {
    match capture {
        Capture::Kinect => &["kinect"],
        Capture::Panoptic => &["panoptic", "cmu"],
    }
}

/// The folder holding a sequence's prediction files.
pub fn sequence_dir(
    pred_dir: &Path,
    capture: Capture,
    sequence: &str,
) -> Result<PathBuf, MethodError> {
    // A sequence name from data on disk becomes part of a path: it must not escape PRED_DIR.
    validate_sequence_name(sequence)?;
    let candidates: Vec<PathBuf> = capture_dirs(capture)
        .iter()
        .map(|c| pred_dir.join(c).join(sequence))
        .collect();
    let found: Vec<&PathBuf> = candidates.iter().filter(|p| p.is_dir()).collect();
    match found.as_slice() {
        [one] => Ok((*one).clone()),
        [] => {
            Err(MethodError::prediction(
                &candidates[0],
                format!(
                "no predictions for {capture} sequence {sequence}: folder missing (looked for {})",
                candidates.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(" and ")
            ),
            ))
        }
        _ => Err(MethodError::prediction(
            found[0],
            format!(
                "predictions for {sequence} exist under both {} and {}; keep one",
                found[0].display(),
                found[1].display()
            ),
        )),
    }
}

/// Read one prediction file of `joints` joints.
pub fn read_pose_file(path: &Path, joints: usize) -> Result<Pose, MethodError> {
    let err = |m: String| MethodError::prediction(path, m);
    let file = match std::fs::File::open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(err("prediction file is missing".into()))
        }
        Err(e) => return Err(MethodError::io(path, e)),
    };
    let meta = file.metadata().map_err(|e| MethodError::io(path, e))?;
    if !meta.is_file() {
        return Err(err("is not a regular file".into()));
    }
    if meta.len() > MAX_PREDICTION_FILE_BYTES {
        return Err(err(format!("is {} bytes; a prediction file holds one pose (limit {MAX_PREDICTION_FILE_BYTES} bytes)", meta.len())));
    }
    // Read through a limit as well, in case the file grows while being read.
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    file.take(MAX_PREDICTION_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| MethodError::io(path, e))?;
    if bytes.len() as u64 > MAX_PREDICTION_FILE_BYTES {
        return Err(err(format!(
            "is larger than the limit of {MAX_PREDICTION_FILE_BYTES} bytes"
        )));
    }
    let text = std::str::from_utf8(&bytes).map_err(|e| err(format!("is not UTF-8 text ({e})")))?;
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let expected = 3 * joints;
    let mut values = Vec::with_capacity(expected);
    for (line_no, line) in text.lines().enumerate() {
        for tok in line
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|t| !t.is_empty())
        {
            let v: f64 = tok.parse().map_err(|_| {
                err(format!(
                    "line {}, value {}: {tok:?} is not a number",
                    line_no + 1,
                    values.len() + 1
                ))
            })?;
            // NaN is how a method says it did not predict (the protocols charge it); an
            // infinity is no pose at all.
            if v.is_infinite() {
                return Err(err(format!(
                    "line {}, value {}: {tok:?} is infinite",
                    line_no + 1,
                    values.len() + 1
                )));
            }
            values.push(v);
        }
    }
    if values.len() != expected {
        return Err(err(format!(
            "has {} numbers, expected {expected} (3 x {joints} joints)",
            values.len()
        )));
    }
    Ok(values.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

/// Every frame's external prediction for `seq`, in the released convention, unchanged.
pub fn read_external(pred_dir: &Path, seq: &SequenceData) -> Result<Vec<Pose>, MethodError> {
    let out = read_external_block(pred_dir, seq)?;
    check_no_extra_prediction(pred_dir, seq.meta.capture, &seq.meta.sequence, seq.frames())?;
    Ok(out)
}

/// The external predictions of the frames of `block` (a block of a sequence from
/// [`you2me_core::format::stream_sequence`], or a whole sequence): files
/// `r{first_frame + 1}.txt` ... in order.
pub fn read_external_block(
    pred_dir: &Path,
    block: &SequenceData,
) -> Result<Vec<Pose>, MethodError> {
    let capture = block.meta.capture;
    let dir = sequence_dir(pred_dir, capture, &block.meta.sequence)?;
    let joints = capture.joint_set().len();
    (block.first_frame + 1..=block.first_frame + block.frames())
        .map(|n| read_pose_file(&dir.join(format!("r{n}.txt")), joints))
        .collect()
}

/// A prediction beyond the sequence's last frame means the files belong to another version
/// of the sequence: an error naming that file.
pub fn check_no_extra_prediction(
    pred_dir: &Path,
    capture: Capture,
    sequence: &str,
    frames: usize,
) -> Result<(), MethodError> {
    let extra = sequence_dir(pred_dir, capture, sequence)?.join(format!("r{}.txt", frames + 1));
    if extra.exists() {
        return Err(MethodError::prediction(
            &extra,
            format!(
                "a prediction for frame {} exists but sequence {sequence} has {frames} frames",
                frames + 1
            ),
        ));
    }
    Ok(())
}

/// Where the predictions of an outside implementation come from.
#[derive(Debug, Clone, PartialEq)]
pub enum ExternalPredictions {
    /// `PRED_DIR/<capture>/<sequence>/r{N}.txt` (INTERFACE.md).
    Folder(PathBuf),
    /// Sequence name -> one pose per frame, in memory.
    InMemory(BTreeMap<String, Vec<Pose>>),
}

impl ExternalPredictions {
    /// The predictions of the frames of `block` (see [`read_external_block`]).
    pub fn block(&self, block: &SequenceData) -> Result<Vec<Pose>, MethodError> {
        match self {
            ExternalPredictions::Folder(dir) => read_external_block(dir, block),
            ExternalPredictions::InMemory(map) => {
                let sequence = &block.meta.sequence;
                let poses = map.get(sequence).ok_or_else(|| MethodError::Sequence {
                    sequence: sequence.clone(),
                    message: "no prediction was given for this sequence".into(),
                })?;
                let (start, end) = (block.first_frame, block.first_frame + block.frames());
                let Some(frames) = poses.get(start..end) else {
                    return Err(MethodError::Sequence {
                        sequence: sequence.clone(),
                        message: format!(
                            "the prediction has {} frames, the sequence more ({} at least)",
                            poses.len(),
                            end
                        ),
                    });
                };
                let joints = block.meta.capture.joint_set().len();
                for (i, pose) in frames.iter().enumerate() {
                    check_in_memory_pose(sequence, start + i + 1, pose, joints)?;
                }
                Ok(frames.to_vec())
            }
        }
    }

    /// After the last block: predictions beyond the sequence's `frames` frames are an error
    /// (see [`check_no_extra_prediction`]).
    pub fn check_complete(
        &self,
        capture: Capture,
        sequence: &str,
        frames: usize,
    ) -> Result<(), MethodError> {
        match self {
            ExternalPredictions::Folder(dir) => {
                check_no_extra_prediction(dir, capture, sequence, frames)
            }
            ExternalPredictions::InMemory(map) => match map.get(sequence) {
                Some(poses) if poses.len() != frames => Err(MethodError::Sequence {
                    sequence: sequence.to_string(),
                    message: format!(
                        "the prediction has {} frames, the sequence {frames}",
                        poses.len()
                    ),
                }),
                _ => Ok(()),
            },
        }
    }
}

/// The checks [`read_pose_file`] makes of a file, made of one pose in memory (frame 1-based).
fn check_in_memory_pose(
    sequence: &str,
    frame: usize,
    pose: &Pose,
    joints: usize,
) -> Result<(), MethodError> {
    let fail = |message: String| {
        Err(MethodError::Frame {
            sequence: sequence.to_string(),
            frame,
            message,
        })
    };
    if pose.len() != joints {
        return fail(format!(
            "the prediction has {} joints, expected {joints}",
            pose.len()
        ));
    }
    if pose.iter().flatten().any(|v| v.is_infinite()) {
        return fail("the prediction holds an infinite value".into());
    }
    Ok(())
}
