//! The `clean` protocol: the paper's stated scoring without the script's accidents
//! (official-protocol.md, "`clean` protocol").
//!
//! * Each skeleton is turned about the vertical axis by its own signed yaw (the atan2 angle of
//!   its horizontal shoulder line), so its shoulders lie along +z, and centred on its body
//!   centre (Kinect SpineMid, Panoptic the midpoint of Neck and BodyCenter).
//! * One scale per sequence, 30 / median ground-truth shoulder width, for both skeletons.
//! * A joint-frame counts only if it is valid in both skeletons (finite, and ground-truth
//!   confidence >= 0 where there is one) and its frame could be aligned; everything else is
//!   left out of numerator and denominator alike and counted in `excluded`.
//! * The Kinect origin joint (SpineMid, zero by construction) is in no average.
//! * Extras: MPJPE (root-relative, no rotation), PA-MPJPE (per-frame similarity Procrustes)
//!   and the acceleration error (second differences of the root-relative joints, cm/frame^2).
//!
//! The vertical axis is y for both captures. Panoptic's being y-down does not matter here:
//! negating y commutes with a rotation about y and leaves every distance unchanged.

use crate::geometry::{dist, is_finite, norm, procrustes_mean_error, sub, Centre};
use crate::score::{PairInput, SequenceScore};
use crate::EvalError;
use you2me_core::frame::median;
use you2me_core::skeleton::{kinect, panoptic};
use you2me_core::Capture;

/// Joint roles for one capture.
pub(crate) struct Layout {
    pub joints: usize,
    pub left: usize,
    pub right: usize,
    pub centre: Centre,
    /// The joint that is the origin (always zero error) and so is never averaged.
    pub origin: Option<usize>,
    pub is_upper: Vec<bool>,
}

pub(crate) fn layout(capture: Capture) -> Layout {
    let set = capture.joint_set();
    let (left, right) = set.shoulders();
    let (centre, origin) = match capture {
        Capture::Kinect => (Centre::Joint(kinect::SPINE_MID), Some(kinect::SPINE_MID)),
        Capture::Panoptic => (
            Centre::Midpoint(panoptic::NECK, panoptic::BODY_CENTER),
            None,
        ),
    };
    let is_upper = (0..set.len()).map(|j| set.is_upper(j)).collect();
    Layout {
        joints: set.len(),
        left,
        right,
        centre,
        origin,
        is_upper,
    }
}

/// Align one skeleton: `rel` = joints minus the body centre (capture axes), `aligned` = `rel`
/// turned about y so that the horizontal shoulder line points to +z. `false` when the frame
/// cannot be aligned (missing centre or shoulders, or a vertical shoulder line).
#[inline]
fn align(l: &Layout, pose: &[[f64; 3]], rel: &mut [[f64; 3]], aligned: &mut [[f64; 3]]) -> bool {
    let s = sub(pose[l.left], pose[l.right]);
    let c = l.centre.of(pose);
    let h = (s[0] * s[0] + s[2] * s[2]).sqrt();
    if !(is_finite(c) && h.is_finite() && h > 1e-9 * norm(s)) {
        return false;
    }
    // theta = atan2(s_x, s_z); rotating by -theta needs only its cosine and sine.
    let (cos, sin) = (s[2] / h, s[0] / h);
    for ((r, a), p) in rel.iter_mut().zip(aligned.iter_mut()).zip(pose) {
        let d = sub(*p, c);
        *r = d;
        *a = [cos * d[0] - sin * d[2], d[1], sin * d[0] + cos * d[2]];
    }
    true
}

#[derive(Default, Clone, Copy)]
struct Acc {
    sum: f64,
    n: u64,
}

impl Acc {
    #[inline]
    fn add(&mut self, v: f64) {
        self.sum += v;
        self.n += 1;
    }
    fn mean(self) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            self.sum / self.n as f64
        }
    }
}

pub(crate) fn score(input: &PairInput<'_>) -> Result<SequenceScore, EvalError> {
    let l = layout(input.capture);
    let j = l.joints;
    let n = input.gt.len();
    let conf_ok = |f: usize, k: usize| -> bool {
        // `!(c < 0)` would let NaN through; a NaN confidence is no confidence.
        input.confidence.is_none_or(|c| c[f][k] >= 0.0)
    };
    let gt_ok = |f: usize, k: usize| is_finite(input.gt[f][k]) && conf_ok(f, k);

    // One scale per sequence from the ground-truth wearer's own shoulders.
    let widths = (0..n)
        .filter(|&f| gt_ok(f, l.left) && gt_ok(f, l.right))
        .map(|f| dist(input.gt[f][l.left], input.gt[f][l.right]));
    let width = median(widths);
    let k_scale = 30.0 / width;
    if !(k_scale.is_finite() && k_scale > 0.0) {
        return Err(input.degenerate(format!(
            "the clean protocol scales by the median ground-truth shoulder width, which is {width} \
             (no frame has valid, distinct shoulders)"
        )));
    }
    let centre_ok = |f: usize| match l.centre {
        Centre::Joint(a) => gt_ok(f, a),
        Centre::Midpoint(a, b) => gt_ok(f, a) && gt_ok(f, b),
    };

    let mut gt_rel = vec![[0.0; 3]; j];
    let mut gt_al = vec![[0.0; 3]; j];
    let mut pr_rel = vec![[0.0; 3]; j];
    let mut pr_al = vec![[0.0; 3]; j];
    // Root-relative joints of the last three frames (NaN where invalid) for the acceleration.
    let mut hist_gt = vec![[[f64::NAN; 3]; 3]; j];
    let mut hist_pr = vec![[[f64::NAN; 3]; 3]; j];
    let mut pa_x: Vec<[f64; 3]> = Vec::with_capacity(j);
    let mut pa_y: Vec<[f64; 3]> = Vec::with_capacity(j);

    let mut upper = Acc::default();
    let mut lower = Acc::default();
    let mut mpjpe = Acc::default();
    let mut pa = Acc::default();
    let mut accel = Acc::default();
    let mut per_joint = vec![Acc::default(); j];
    let mut errors = Vec::with_capacity(n * j);
    let mut frames = 0u64;
    let mut excluded = 0u64;
    let scored_joints = j - usize::from(l.origin.is_some());

    for f in 0..n {
        let (gt, pred) = (&input.gt[f], &input.pred[f]);
        let slot = f % 3;
        let frame_ok = gt_ok(f, l.left)
            && gt_ok(f, l.right)
            && centre_ok(f)
            && align(&l, gt, &mut gt_rel, &mut gt_al)
            && align(&l, pred, &mut pr_rel, &mut pr_al);
        if !frame_ok {
            excluded += scored_joints as u64;
            errors.extend(std::iter::repeat_n(f64::NAN, j));
            for k in 0..j {
                hist_gt[k][slot] = [f64::NAN; 3];
                hist_pr[k][slot] = [f64::NAN; 3];
            }
            continue;
        }
        frames += 1;
        pa_x.clear();
        pa_y.clear();
        for k in 0..j {
            let valid = Some(k) != l.origin && gt_ok(f, k) && is_finite(pred[k]);
            if !valid {
                if Some(k) != l.origin {
                    excluded += 1;
                }
                errors.push(f64::NAN);
                hist_gt[k][slot] = [f64::NAN; 3];
                hist_pr[k][slot] = [f64::NAN; 3];
                continue;
            }
            let e = dist(gt_al[k], pr_al[k]) * k_scale;
            errors.push(e);
            per_joint[k].add(e);
            if l.is_upper[k] {
                upper.add(e)
            } else {
                lower.add(e)
            }
            mpjpe.add(dist(gt_rel[k], pr_rel[k]) * k_scale);
            pa_x.push(pr_rel[k]);
            pa_y.push(gt_rel[k]);
            hist_gt[k][slot] = gt_rel[k];
            hist_pr[k][slot] = pr_rel[k];
        }
        if let Some(e) = procrustes_mean_error(&pa_x, &pa_y) {
            pa.add(e * k_scale);
        }
        if f >= 2 {
            let (a, b, c) = ((f - 2) % 3, (f - 1) % 3, slot);
            for k in 0..j {
                let (g, p) = (&hist_gt[k], &hist_pr[k]);
                let mut d = [0.0; 3];
                for (x, dx) in d.iter_mut().enumerate() {
                    let ag = g[c][x] - 2.0 * g[b][x] + g[a][x];
                    let ap = p[c][x] - 2.0 * p[b][x] + p[a][x];
                    *dx = ag - ap;
                }
                // NaN anywhere in the three frames (invalid joint or frame) skips it.
                let e = norm(d);
                if e.is_finite() {
                    accel.add(e * k_scale);
                }
            }
        }
    }
    let all = Acc {
        sum: upper.sum + lower.sum,
        n: upper.n + lower.n,
    };
    Ok(SequenceScore {
        frames,
        excluded,
        upper: upper.mean(),
        lower: lower.mean(),
        all: all.mean(),
        mpjpe: mpjpe.mean(),
        pa_mpjpe: pa.mean(),
        accel: accel.mean(),
        per_joint: per_joint.iter().map(|a| a.mean()).collect(),
        per_joint_weight: per_joint.iter().map(|a| a.n as f64).collect(),
        errors_cm: errors,
    })
}
