//! Per-frame network inputs: m_t, o_t and s_t of a sequence, standardised as at training.
//!
//! * m_t: the 135 homography numbers, standardised per dimension with the training mean and
//!   deviation and clamped to +-10. The raw stack mixes entries near 1 with translations of
//!   tens of pixels; unscaled, the translations would dominate the first LSTM layer's input.
//! * o_t (OpenPose): the paper's 50 numbers (x / width, y / height, 0 for missing joints),
//!   then standardised per dimension with training statistics that include the zeros. Raw,
//!   every coordinate sits near 0.5 and moves by about 0.1, which the first layer learned from
//!   far too slowly (on synthetic data the raw input was ignored entirely in a small budget);
//!   a missing joint still maps to its own distinct value, so the zeros keep their signal.
//! * o_t (GT 3D): the interactee's 3D joints in the interactee's own person-centric frame
//!   (its chest at the origin, its shoulders giving the yaw, the capture's up, unit its
//!   shoulder width), standardised; missing values -> 0 (the training mean). Never in the
//!   wearer's frame: that frame comes from the wearer's ground-truth shoulders, so the input
//!   would carry the heading the model is to predict. A test-time system could know a chest
//!   camera's frame instead, but the release stores no camera pose (only frame-to-frame
//!   homographies), so the camera-relative root is left out; where the interactee stands in
//!   the image is what the OpenPose o_t carries.
//! * s_t: the scene feature, standardised per dimension; the network's W_x and batch norm
//!   act on that.

use crate::config::OtInput;
use crate::error::ModelError;
use serde::{Deserialize, Serialize};
use you2me_baselines::posture::{classify_sequence, DEFAULT_SIT_RATIO};
use you2me_core::format::SequenceData;
use you2me_core::frame::to_person_centric;
use you2me_core::PersonCentricPose;

/// Numbers per frame in the homography stack.
pub const M_DIM: usize = 135;
use crate::openpose::keypoint;
pub use crate::openpose::OPENPOSE_DIM;
/// Numbers per frame of the centred OpenPose o_t: 25 centred keypoints, the neck, the length.
pub const CENTRED_DIM: usize = OPENPOSE_DIM + 3;
/// BODY_25 indices of the neck and the mid-hip, the two ends of the centred o_t's unit.
const NECK: usize = 1;
const MID_HIP: usize = 8;
/// Shortest neck-to-mid-hip length (in image fractions) that still sets a scale: below it the
/// torso is a point (or a detector glitch) and dividing by it would blow the keypoints up.
const MIN_TORSO: f64 = 1e-3;
/// Clamp of standardised inputs, so one degenerate homography cannot dominate a batch.
const Z_CLAMP: f64 = 10.0;

/// Per-dimension standardisation fitted on training frames (non-finite values ignored).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Standardiser {
    pub mean: Vec<f64>,
    pub std: Vec<f64>,
}

impl Standardiser {
    pub fn fit<'a>(rows: impl Iterator<Item = &'a [f64]>, dim: usize) -> Standardiser {
        let mut n = vec![0usize; dim];
        let mut s = vec![0.0f64; dim];
        let mut s2 = vec![0.0f64; dim];
        for r in rows {
            for (d, &v) in r.iter().enumerate().take(dim) {
                if v.is_finite() {
                    n[d] += 1;
                    s[d] += v;
                    s2[d] += v * v;
                }
            }
        }
        let mut mean = vec![0.0; dim];
        let mut std = vec![1.0; dim];
        for d in 0..dim {
            if n[d] > 0 {
                mean[d] = s[d] / n[d] as f64;
                let var = (s2[d] / n[d] as f64 - mean[d] * mean[d]).max(0.0);
                // A constant dimension carries nothing; dividing by ~0 would only amplify noise.
                std[d] = if var.sqrt() > 1e-6 { var.sqrt() } else { 1.0 };
            }
        }
        Standardiser { mean, std }
    }

    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    fn apply_into(&self, x: &[f64], out: &mut [f32]) {
        for (d, o) in out.iter_mut().enumerate().take(self.dim()) {
            let v = x.get(d).copied().unwrap_or(f64::NAN);
            *o = if v.is_finite() {
                ((v - self.mean[d]) / self.std[d]).clamp(-Z_CLAMP, Z_CLAMP) as f32
            } else {
                0.0
            };
        }
    }
}

/// Everything needed to turn a sequence into network inputs, fitted on the training frames of
/// one capture and saved with the model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InputSpec {
    pub use_ot: bool,
    pub ot_input: OtInput,
    /// Numbers of o_t per frame (0 without o_t).
    pub ot_dim: usize,
    /// Numbers of s_t per frame (0 when x_t is not used).
    pub scene_dim: usize,
    pub scene_extractor: Option<String>,
    pub m_norm: Standardiser,
    /// Standardisation of o_t (present whenever o_t is used).
    pub o_norm: Option<Standardiser>,
    pub s_norm: Option<Standardiser>,
    /// The average standing o_t of the training set, raw (the `Still` source).
    pub still_ot: Vec<f64>,
    /// The keypoints-to-3D lifter of `ot_input: openpose_lifted`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lifter: Option<crate::lift::Lifter>,
    /// The frame of a 3D o_t (`gt3d`, and the lifter's target): [`OT_FRAME_INTERACTEE`].
    /// Models saved without it expressed Panoptic's in the wearer's frame and are refused.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ot_frame: Option<String>,
}

/// [`InputSpec::ot_frame`] of a 3D o_t in the interactee's own person-centric frame.
pub const OT_FRAME_INTERACTEE: &str = "interactee";

impl OtInput {
    /// Whether this o_t is a 3D pose of the interactee (and so has a frame).
    pub fn is_3d(self) -> bool {
        matches!(self, OtInput::Gt3d | OtInput::OpenposeLifted)
    }
}

impl InputSpec {
    /// Columns of the per-frame static input: m_t then o_t.
    pub fn static_dim(&self) -> usize {
        M_DIM + self.ot_dim
    }
}

/// A sequence's inputs, one row per frame, row-major f32.
#[derive(Debug, Clone)]
pub struct Inputs {
    pub frames: usize,
    pub static_dim: usize,
    pub scene_dim: usize,
    /// frames x (m_t (135) | o_t)
    pub stat: Vec<f32>,
    /// frames x s_t (empty when the model has no x_t)
    pub scene: Vec<f32>,
}

/// The OpenPose o_t of every frame (50 numbers each).
pub fn openpose_rows(seq: &SequenceData) -> Result<Vec<Vec<f64>>, ModelError> {
    seq.keypoints
        .iter()
        .enumerate()
        .map(|(i, k)| {
            let row = k.normalised();
            if row.len() != OPENPOSE_DIM {
                return Err(ModelError::sequence(
                    &seq.meta.sequence,
                    format!(
                        "frame {}: OpenPose keypoints give {} numbers, expected {OPENPOSE_DIM}",
                        i + 1,
                        row.len()
                    ),
                ));
            }
            Ok(row)
        })
        .collect()
}

/// One frame's OpenPose o_t (50 numbers, 0 for a missed joint) re-expressed relative to the
/// interactee's neck ([`OtInput::OpenposeCentred`]): keypoint k becomes
/// `(p_k - p_neck) / |p_neck - p_midhip|` (0 when k, the neck or the mid-hip is missed, or the
/// torso is shorter than [`MIN_TORSO`]), followed by the neck's position and that length
/// (0 when unknown), so a missed detection stays all zeros.
pub fn centre_openpose(row: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; CENTRED_DIM];
    let point = |k: usize| keypoint(row, k);
    let (Some(neck), Some(hip)) = (point(NECK), point(MID_HIP)) else {
        return out;
    };
    let torso = ((neck[0] - hip[0]).powi(2) + (neck[1] - hip[1]).powi(2)).sqrt();
    if torso < MIN_TORSO {
        return out;
    }
    for k in 0..OPENPOSE_DIM / 2 {
        if let Some(p) = point(k) {
            out[2 * k] = (p[0] - neck[0]) / torso;
            out[2 * k + 1] = (p[1] - neck[1]) / torso;
        }
    }
    out[OPENPOSE_DIM] = neck[0];
    out[OPENPOSE_DIM + 1] = neck[1];
    out[OPENPOSE_DIM + 2] = torso;
    out
}

/// The interactee's 3D pose of every frame in its own person-centric frame (module docs), 3J
/// numbers each; NaN where it is undefined. Nothing of the wearer enters it.
pub fn gt3d_rows(seq: &SequenceData) -> Result<Vec<Vec<f64>>, ModelError> {
    let capture = seq.meta.capture;
    let j = seq.joint_set().len();
    let inter = seq.interactee_released.as_ref().ok_or_else(|| {
        ModelError::sequence(
            &seq.meta.sequence,
            "has no interactee 3D ground truth (needed for GT-3D o_t)",
        )
    })?;
    if inter.len() != seq.frames() {
        return Err(ModelError::sequence(
            &seq.meta.sequence,
            format!(
                "has {} interactee poses for {} frames",
                inter.len(),
                seq.frames()
            ),
        ));
    }
    let nan = vec![f64::NAN; 3 * j];
    let mut out = Vec::with_capacity(inter.len());
    for (t, pose) in inter.iter().enumerate() {
        if pose.len() != j {
            return Err(ModelError::sequence(
                &seq.meta.sequence,
                format!(
                    "frame {}: interactee pose has {} joints, expected {j}",
                    t + 1,
                    pose.len()
                ),
            ));
        }
        let pc = to_person_centric(capture, pose).ok().map(|(p, _)| p);
        out.push(match pc {
            Some(p) => p.iter().flat_map(|q| q.iter().copied()).collect(),
            None => nan.clone(),
        });
    }
    Ok(out)
}

/// The o_t rows a model trained with `input` consumes, from the sequence itself (`lifter`:
/// the model's, for `openpose_lifted`).
pub fn native_rows(
    input: OtInput,
    lifter: Option<&crate::lift::Lifter>,
    seq: &SequenceData,
) -> Result<Vec<Vec<f64>>, ModelError> {
    match input {
        OtInput::OpenposeLifted => {
            let lifter = lifter.ok_or_else(|| {
                ModelError::sequence(
                    &seq.meta.sequence,
                    "internal: openpose_lifted o_t without the model's lifter",
                )
            })?;
            Ok(openpose_rows(seq)?
                .iter()
                .map(|r| lifter.apply(r))
                .collect())
        }
        OtInput::Openpose => openpose_rows(seq),
        OtInput::OpenposeCentred => Ok(openpose_rows(seq)?
            .iter()
            .map(|r| centre_openpose(r))
            .collect()),
        OtInput::OpenposeArticulation => Ok(openpose_rows(seq)?
            .iter()
            .map(|r| centre_openpose(r)[..OPENPOSE_DIM].to_vec())
            .collect()),
        OtInput::Gt3d => gt3d_rows(seq),
    }
}

/// Frames in which the interactee stands: from its 3D pose when the sequence has one (the
/// posture rule of the baselines, in the interactee's own person-centric frame), otherwise
/// every frame counts.
fn interactee_standing(seq: &SequenceData) -> Vec<bool> {
    let n = seq.frames();
    let Some(inter) = seq.interactee_released.as_ref() else {
        return vec![true; n];
    };
    let set = seq.joint_set();
    let own: Vec<PersonCentricPose> = inter
        .iter()
        .map(|p| {
            to_person_centric(seq.meta.capture, p)
                .map(|(q, _)| q)
                .unwrap_or_else(|_| PersonCentricPose::missing(set.len()))
        })
        .collect();
    let (labels, _) = classify_sequence(set, &own, DEFAULT_SIT_RATIO);
    let standing: Vec<bool> = labels.iter().map(|l| *l == Some(false)).collect();
    if standing.iter().any(|&s| s) {
        standing
    } else {
        vec![true; n]
    }
}

/// The `Still` o_t: per coordinate, the mean over the training frames in which the
/// interactee stands and the value is present (OpenPose: the joint was detected, i.e. not
/// (0, 0); GT 3D: finite), so missing joints do not pull the skeleton toward the origin.
/// The centred input's Still is the raw OpenPose Still, centred: a mean of centred rows would
/// count a keypoint's legitimate 0 (the neck itself) as missing.
pub fn still_ot(
    input: OtInput,
    seqs: &[&SequenceData],
    rows: &[Vec<Vec<f64>>],
    dim: usize,
) -> Result<Vec<f64>, ModelError> {
    if matches!(
        input,
        OtInput::OpenposeCentred | OtInput::OpenposeArticulation
    ) {
        let raw: Vec<Vec<Vec<f64>>> = seqs
            .iter()
            .map(|s| openpose_rows(s))
            .collect::<Result<_, _>>()?;
        let mut centred = centre_openpose(&still_ot(OtInput::Openpose, seqs, &raw, OPENPOSE_DIM)?);
        centred.truncate(dim);
        return Ok(centred);
    }
    let mut s = vec![0.0f64; dim];
    let mut n = vec![0usize; dim];
    for (seq, rows) in seqs.iter().zip(rows) {
        let standing = interactee_standing(seq);
        for (row, st) in rows.iter().zip(standing) {
            if !st {
                continue;
            }
            match input {
                OtInput::Openpose => {
                    for (k, xy) in row.chunks_exact(2).enumerate() {
                        if xy[0] != 0.0 || xy[1] != 0.0 {
                            for c in 0..2 {
                                s[2 * k + c] += xy[c];
                                n[2 * k + c] += 1;
                            }
                        }
                    }
                }
                OtInput::Gt3d
                | OtInput::OpenposeCentred
                | OtInput::OpenposeArticulation
                | OtInput::OpenposeLifted => {
                    for (d, &v) in row.iter().enumerate().take(dim) {
                        if v.is_finite() {
                            s[d] += v;
                            n[d] += 1;
                        }
                    }
                }
            }
        }
    }
    Ok(s.iter()
        .zip(&n)
        .map(|(&a, &c)| if c > 0 { a / c as f64 } else { 0.0 })
        .collect())
}

/// Build one sequence's inputs. `ot` holds one raw o_t row per frame (required when the model
/// uses o_t).
pub fn assemble(
    spec: &InputSpec,
    seq: &SequenceData,
    ot: Option<&[Vec<f64>]>,
) -> Result<Inputs, ModelError> {
    let n = seq.frames();
    let name = &seq.meta.sequence;
    if seq.homography.len() != n {
        return Err(ModelError::sequence(
            name,
            format!(
                "has {} homography stacks for {n} frames",
                seq.homography.len()
            ),
        ));
    }
    let sd = spec.static_dim();
    let mut stat = vec![0.0f32; n * sd];
    for (t, h) in seq.homography.iter().enumerate() {
        if h.len() != M_DIM {
            return Err(ModelError::sequence(
                name,
                format!(
                    "frame {}: homography stack has {} numbers, expected {M_DIM}",
                    t + 1,
                    h.len()
                ),
            ));
        }
        spec.m_norm.apply_into(h, &mut stat[t * sd..t * sd + M_DIM]);
    }
    if spec.use_ot {
        let rows = ot.ok_or_else(|| {
            ModelError::sequence(name, "internal: the model uses o_t but none was given")
        })?;
        if rows.len() != n {
            return Err(ModelError::sequence(
                name,
                format!("o_t has {} rows for {n} frames", rows.len()),
            ));
        }
        for (t, row) in rows.iter().enumerate() {
            if row.len() != spec.ot_dim {
                return Err(ModelError::sequence(
                    name,
                    format!(
                        "frame {}: o_t has {} numbers, the model expects {}",
                        t + 1,
                        row.len(),
                        spec.ot_dim
                    ),
                ));
            }
            let dst = &mut stat[t * sd + M_DIM..(t + 1) * sd];
            match &spec.o_norm {
                Some(norm) => norm.apply_into(row, dst),
                None => {
                    for (d, &v) in dst.iter_mut().zip(row) {
                        *d = if v.is_finite() { v as f32 } else { 0.0 };
                    }
                }
            }
        }
    }
    let mut scene = Vec::new();
    if spec.scene_dim > 0 {
        let s = seq.scene.as_ref().ok_or_else(|| {
            ModelError::sequence(
                name,
                format!(
                    "has no scene feature, but the model uses x_t (trained with extractor {:?}, {} numbers); \
                     re-ingest with a scene extractor or use a model trained without x_t (ours-no-xt)",
                    spec.scene_extractor.as_deref().unwrap_or("?"),
                    spec.scene_dim
                ),
            )
        })?;
        if s.len() != n {
            return Err(ModelError::sequence(
                name,
                format!("has {} scene features for {n} frames", s.len()),
            ));
        }
        if seq.meta.scene_extractor.is_some()
            && spec.scene_extractor.is_some()
            && seq.meta.scene_extractor != spec.scene_extractor
        {
            return Err(ModelError::sequence(
                name,
                format!(
                    "scene features come from extractor {:?}, the model was trained on {:?}",
                    seq.meta.scene_extractor.as_deref().unwrap_or("?"),
                    spec.scene_extractor.as_deref().unwrap_or("?")
                ),
            ));
        }
        let norm = spec
            .s_norm
            .as_ref()
            .ok_or_else(|| ModelError::sequence(name, "internal: scene normaliser missing"))?;
        scene = vec![0.0f32; n * spec.scene_dim];
        let mut tmp = vec![0.0f64; spec.scene_dim];
        for (t, row) in s.iter().enumerate() {
            if row.len() != spec.scene_dim {
                return Err(ModelError::sequence(
                    name,
                    format!(
                        "frame {}: scene feature has {} numbers, the model expects {}",
                        t + 1,
                        row.len(),
                        spec.scene_dim
                    ),
                ));
            }
            for (d, &v) in tmp.iter_mut().zip(row) {
                *d = v as f64;
            }
            norm.apply_into(
                &tmp,
                &mut scene[t * spec.scene_dim..(t + 1) * spec.scene_dim],
            );
        }
    }
    Ok(Inputs {
        frames: n,
        static_dim: sd,
        scene_dim: spec.scene_dim,
        stat,
        scene,
    })
}

/// Training windows of one sequence as (start, length), 0-based and end-exclusive.
///
/// The official loader (`build_annotation.py`) emits window ends C, C-32, ... while they are
/// greater than W, then always the first window; it reads window `end` as 1-based frames
/// end-W .. end-1, so the last frame is never used. Here the same ends are read as 0-based
/// exclusive ends, which gives the same count and spacing and uses every frame. A sequence
/// shorter than W is one shorter window.
pub fn windows(frames: usize, w: usize, step: usize) -> Vec<(usize, usize)> {
    if frames == 0 || w == 0 || step == 0 {
        return Vec::new();
    }
    if frames <= w {
        return vec![(0, frames)];
    }
    let mut out = Vec::new();
    let mut end = frames;
    while end > w {
        out.push((end - w, w));
        end = match end.checked_sub(step) {
            Some(e) => e,
            None => break,
        };
    }
    out.push((0, w));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centring_removes_a_shift_of_the_whole_detection() {
        let mut row = vec![0.0; OPENPOSE_DIM];
        // neck (0.5, 0.3), mid-hip (0.5, 0.5), right wrist (0.6, 0.45); the rest missed
        for (k, x, y) in [(NECK, 0.5, 0.3), (MID_HIP, 0.5, 0.5), (4, 0.6, 0.45)] {
            row[2 * k] = x;
            row[2 * k + 1] = y;
        }
        let c = centre_openpose(&row);
        assert_eq!(c.len(), CENTRED_DIM);
        assert!(
            (c[8] - 0.5).abs() < 1e-12 && (c[9] - 0.75).abs() < 1e-12,
            "wrist {:?}",
            &c[8..10]
        );
        assert_eq!(&c[2 * NECK..2 * NECK + 2], &[0.0, 0.0]);
        assert!((c[2 * MID_HIP + 1] - 1.0).abs() < 1e-12);
        assert_eq!(c[2 * 5], 0.0, "a missed joint stays 0");
        assert_eq!(&c[OPENPOSE_DIM..OPENPOSE_DIM + 2], &[0.5, 0.3]);
        assert!(
            (c[OPENPOSE_DIM + 2] - 0.2).abs() < 1e-12,
            "torso {}",
            c[OPENPOSE_DIM + 2]
        );
        // the camera turning shifts every keypoint alike: only the neck position changes
        let shifted: Vec<f64> = row
            .iter()
            .enumerate()
            .map(|(i, &v)| {
                if v == 0.0 {
                    0.0
                } else {
                    v + if i % 2 == 0 { 0.1 } else { -0.05 }
                }
            })
            .collect();
        let d = centre_openpose(&shifted);
        for i in 0..OPENPOSE_DIM {
            assert!(
                (c[i] - d[i]).abs() < 1e-9,
                "coordinate {i}: {} vs {}",
                c[i],
                d[i]
            );
        }
        assert!((d[OPENPOSE_DIM] - 0.6).abs() < 1e-12);
        // without a neck or a mid-hip there is no frame: all zeros, like a missed detection
        let mut no_hip = row.clone();
        no_hip[2 * MID_HIP] = 0.0;
        no_hip[2 * MID_HIP + 1] = 0.0;
        assert!(centre_openpose(&no_hip).iter().all(|&v| v == 0.0));
        assert!(centre_openpose(&[0.0; OPENPOSE_DIM])
            .iter()
            .all(|&v| v == 0.0));
        // the articulation input is the centred keypoints without the neck and the length
        let seq = crate::synthetic::sequence(&crate::synthetic::SynthOptions::new("c", 40, 3));
        let centred = native_rows(OtInput::OpenposeCentred, None, &seq).unwrap();
        let art = native_rows(OtInput::OpenposeArticulation, None, &seq).unwrap();
        assert!(centred.iter().zip(&art).all(|(c, a)| c.len() == CENTRED_DIM
            && a.len() == OPENPOSE_DIM
            && c[..OPENPOSE_DIM] == a[..]));
    }

    #[test]
    fn windows_follow_the_official_count() {
        // ceil((C - W) / 32) + 1 windows (dataset-formats §6)
        for (c, w) in [
            (1000usize, 512usize),
            (513, 512),
            (545, 512),
            (2000, 64),
            (64, 64),
            (30, 64),
        ] {
            let ws = windows(c, w, 32);
            let expect = if c <= w { 1 } else { (c - w).div_ceil(32) + 1 };
            assert_eq!(ws.len(), expect, "C={c} W={w}");
            assert!(ws.iter().all(|&(s, l)| s + l <= c && l == w.min(c)));
            assert_eq!(ws.last(), Some(&(0, w.min(c))));
            assert_eq!(
                ws[0].0 + ws[0].1,
                c,
                "the first window ends at the last frame"
            );
        }
        assert!(windows(0, 64, 32).is_empty());
    }

    #[test]
    fn standardiser_ignores_nan_and_constant_dims() {
        let rows = [vec![1.0, 5.0, f64::NAN], vec![3.0, 5.0, 2.0]];
        let s = Standardiser::fit(rows.iter().map(|r| r.as_slice()), 3);
        assert_eq!(s.mean, vec![2.0, 5.0, 2.0]);
        assert_eq!(s.std, vec![1.0, 1.0, 1.0]);
        let mut out = [0.0f32; 3];
        s.apply_into(&[4.0, f64::NAN, 1e9], &mut out);
        assert_eq!(out, [2.0, 0.0, 10.0]);
    }
}
