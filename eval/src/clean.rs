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
use crate::score::SequenceScore;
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

/// The ground-truth shoulder widths of a sequence, collected before scoring: the clean
/// protocol's one scale per sequence is 30 / their median.
#[derive(Debug, Clone, Default)]
pub struct ShoulderWidths {
    widths: Vec<f64>,
}

impl ShoulderWidths {
    /// Add frames of ground truth (with their confidence, where the capture has one).
    pub fn push(&mut self, capture: Capture, gt: &[you2me_core::Pose], confidence: Option<&[Vec<f64>]>) {
        for (f, pose) in gt.iter().enumerate() {
            self.push_frame(capture, pose, confidence.and_then(|c| c.get(f)).map(Vec::as_slice));
        }
    }

    /// Add one frame of ground truth.
    pub fn push_frame(&mut self, capture: Capture, pose: &[[f64; 3]], confidence: Option<&[f64]>) {
        let (left, right) = capture.joint_set().shoulders();
        if left < pose.len() && right < pose.len() && confidence.is_none_or(|c| left < c.len() && right < c.len()) {
            if joint_ok(pose, confidence, left) && joint_ok(pose, confidence, right) {
                self.widths.push(dist(pose[left], pose[right]));
            }
        }
    }

    /// 30 / the median width.
    pub(crate) fn scale(&self) -> f64 {
        30.0 / median(self.widths.iter().copied())
    }
}

/// A ground-truth joint that counts: finite, and confidence >= 0 where there is one (`!(c <
/// 0)` would let NaN through; a NaN confidence is no confidence).
#[inline]
fn joint_ok(pose: &[[f64; 3]], conf: Option<&[f64]>, k: usize) -> bool {
    is_finite(pose[k]) && conf.is_none_or(|c| c[k] >= 0.0)
}

/// The clean protocol over one sequence, fed frame by frame.
pub(crate) struct Scorer {
    l: Layout,
    k_scale: f64,
    /// Frames pushed so far (the 0-based index of the next one).
    f: usize,
    gt_rel: Vec<[f64; 3]>,
    gt_al: Vec<[f64; 3]>,
    pr_rel: Vec<[f64; 3]>,
    pr_al: Vec<[f64; 3]>,
    // Root-relative joints of the last three frames (NaN where invalid) for the acceleration.
    hist_gt: Vec<[[f64; 3]; 3]>,
    hist_pr: Vec<[[f64; 3]; 3]>,
    pa_x: Vec<[f64; 3]>,
    pa_y: Vec<[f64; 3]>,
    upper: Acc,
    lower: Acc,
    mpjpe: Acc,
    pa: Acc,
    accel: Acc,
    per_joint: Vec<Acc>,
    frames: u64,
    excluded: u64,
}

impl Scorer {
    /// `Err(why)` when the widths give no usable scale.
    pub(crate) fn new(capture: Capture, widths: &ShoulderWidths) -> Result<Scorer, String> {
        let l = layout(capture);
        let j = l.joints;
        let k_scale = widths.scale();
        if !(k_scale.is_finite() && k_scale > 0.0) {
            return Err(format!(
                "the clean protocol scales by the median ground-truth shoulder width, which is {} \
                 (no frame has valid, distinct shoulders)",
                30.0 / k_scale
            ));
        }
        Ok(Scorer {
            l,
            k_scale,
            f: 0,
            gt_rel: vec![[0.0; 3]; j],
            gt_al: vec![[0.0; 3]; j],
            pr_rel: vec![[0.0; 3]; j],
            pr_al: vec![[0.0; 3]; j],
            hist_gt: vec![[[f64::NAN; 3]; 3]; j],
            hist_pr: vec![[[f64::NAN; 3]; 3]; j],
            pa_x: Vec::with_capacity(j),
            pa_y: Vec::with_capacity(j),
            upper: Acc::default(),
            lower: Acc::default(),
            mpjpe: Acc::default(),
            pa: Acc::default(),
            accel: Acc::default(),
            per_joint: vec![Acc::default(); j],
            frames: 0,
            excluded: 0,
        })
    }

    /// Score the next frame; its per-joint errors (cm, NaN where excluded) go to `errors`.
    pub(crate) fn push(&mut self, gt: &[[f64; 3]], conf: Option<&[f64]>, pred: &[[f64; 3]], errors: &mut Vec<f64>) {
        let l = &self.l;
        let j = l.joints;
        let k_scale = self.k_scale;
        let f = self.f;
        self.f += 1;
        let slot = f % 3;
        let gt_ok = |k: usize| joint_ok(gt, conf, k);
        let centre_ok = match l.centre {
            Centre::Joint(a) => gt_ok(a),
            Centre::Midpoint(a, b) => gt_ok(a) && gt_ok(b),
        };
        let frame_ok = gt_ok(l.left)
            && gt_ok(l.right)
            && centre_ok
            && align(l, gt, &mut self.gt_rel, &mut self.gt_al)
            && align(l, pred, &mut self.pr_rel, &mut self.pr_al);
        let scored_joints = j - usize::from(l.origin.is_some());
        if !frame_ok {
            self.excluded += scored_joints as u64;
            errors.extend(std::iter::repeat_n(f64::NAN, j));
            for k in 0..j {
                self.hist_gt[k][slot] = [f64::NAN; 3];
                self.hist_pr[k][slot] = [f64::NAN; 3];
            }
            return;
        }
        self.frames += 1;
        self.pa_x.clear();
        self.pa_y.clear();
        for k in 0..j {
            let valid = Some(k) != l.origin && gt_ok(k) && is_finite(pred[k]);
            if !valid {
                if Some(k) != l.origin {
                    self.excluded += 1;
                }
                errors.push(f64::NAN);
                self.hist_gt[k][slot] = [f64::NAN; 3];
                self.hist_pr[k][slot] = [f64::NAN; 3];
                continue;
            }
            let e = dist(self.gt_al[k], self.pr_al[k]) * k_scale;
            errors.push(e);
            self.per_joint[k].add(e);
            if l.is_upper[k] {
                self.upper.add(e)
            } else {
                self.lower.add(e)
            }
            self.mpjpe.add(dist(self.gt_rel[k], self.pr_rel[k]) * k_scale);
            self.pa_x.push(self.pr_rel[k]);
            self.pa_y.push(self.gt_rel[k]);
            self.hist_gt[k][slot] = self.gt_rel[k];
            self.hist_pr[k][slot] = self.pr_rel[k];
        }
        if let Some(e) = procrustes_mean_error(&self.pa_x, &self.pa_y) {
            self.pa.add(e * k_scale);
        }
        if f >= 2 {
            let (a, b, c) = ((f - 2) % 3, (f - 1) % 3, slot);
            for k in 0..j {
                let (g, p) = (&self.hist_gt[k], &self.hist_pr[k]);
                let mut d = [0.0; 3];
                for (x, dx) in d.iter_mut().enumerate() {
                    let ag = g[c][x] - 2.0 * g[b][x] + g[a][x];
                    let ap = p[c][x] - 2.0 * p[b][x] + p[a][x];
                    *dx = ag - ap;
                }
                // NaN anywhere in the three frames (invalid joint or frame) skips it.
                let e = norm(d);
                if e.is_finite() {
                    self.accel.add(e * k_scale);
                }
            }
        }
    }

    /// The sequence's numbers (errors were handed out frame by frame, so none here).
    pub(crate) fn finish(self) -> SequenceScore {
        let all = Acc {
            sum: self.upper.sum + self.lower.sum,
            n: self.upper.n + self.lower.n,
        };
        SequenceScore {
            frames: self.frames,
            excluded: self.excluded,
            upper: self.upper.mean(),
            lower: self.lower.mean(),
            all: all.mean(),
            mpjpe: self.mpjpe.mean(),
            pa_mpjpe: self.pa.mean(),
            accel: self.accel.mean(),
            per_joint: self.per_joint.iter().map(|a| a.mean()).collect(),
            per_joint_weight: self.per_joint.iter().map(|a| a.n as f64).collect(),
        }
    }
}
