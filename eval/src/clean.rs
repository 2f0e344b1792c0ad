//! The `clean` protocol: the paper's stated scoring without the script's accidents
//! (official-protocol.md, "`clean` protocol").
//!
//! * Each skeleton is turned about the vertical axis by its own signed yaw (the atan2 angle of
//!   its horizontal shoulder line), so its shoulders lie along +z, and centred on its body
//!   centre (Kinect SpineMid, Panoptic the midpoint of Neck and BodyCenter).
//! * One scale per sequence, 30 / median ground-truth shoulder width, for both skeletons.
//! * Only invalid ground truth is left out: a joint-frame counts if the ground-truth joint is
//!   finite (and its confidence >= 0 where there is one) and the ground-truth frame can be
//!   aligned; the rest is left out of numerator and denominator alike and counted in
//!   `excluded`.
//! * A frame the method did not predict (any joint not a finite number, or shoulders that
//!   cannot be aligned) is charged, not dropped: it is scored as the fallback pose, the mean
//!   person-centric wearer pose of the training split, and `coverage` counts the frames that
//!   were predicted.
//! * The Kinect origin joint (SpineMid, zero by construction) is in no average.
//! * Extras: MPJPE and the acceleration error (second differences, cm/frame^2) in the
//!   ground-truth wearer's own body frame, both skeletons root-relative (each centred on its
//!   own body centre) and turned by the ground truth's yaw, so that a wrong torso turn costs;
//!   PA-MPJPE (per-frame similarity Procrustes), which forgives it.
//! * A person-centric prediction (what the paper's methods output, in the units and frame of
//!   the `/wearer/pose_person_centric` topic) is put into capture coordinates through the
//!   ground truth's own body frame of the same frame ([`BodyFrame::invert`]): origin, axes and
//!   that frame's shoulder width. A perfect person-centric prediction then scores 0 whichever
//!   way the wearer faces.
//!
//! The vertical axis is y for both captures. Panoptic's being y-down does not matter here:
//! every number is a distance between two skeletons turned about y alike, and the body frame
//! differs from the aligned axes by a fixed proper rotation.

use crate::geometry::{dist, is_finite, norm, procrustes_mean_error, sub, Centre};
use crate::prediction::PredictedPose;
use crate::score::SequenceScore;
use you2me_core::frame::REFERENCE_SHOULDER_CM;
use you2me_core::frame::{median, BodyFrame};
use you2me_core::skeleton::{kinect, panoptic, shoulder_width};
use you2me_core::Capture;
use you2me_core::{PersonCentricPose, ReleasedPose};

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

/// The turn about y that brings a skeleton's horizontal shoulder line to +z, as the cosine
/// and sine of its yaw.
#[derive(Debug, Clone, Copy)]
struct Yaw {
    cos: f64,
    sin: f64,
}

impl Yaw {
    #[inline]
    fn turn(self, d: [f64; 3]) -> [f64; 3] {
        [
            self.cos * d[0] - self.sin * d[2],
            d[1],
            self.sin * d[0] + self.cos * d[2],
        ]
    }
}

/// Align one skeleton: `rel` = joints minus the body centre (capture axes), `aligned` = `rel`
/// turned about y so that the horizontal shoulder line points to +z. `None` when the frame
/// cannot be aligned (missing centre or shoulders, or a vertical shoulder line).
#[inline]
fn align(
    l: &Layout,
    pose: &[[f64; 3]],
    rel: &mut [[f64; 3]],
    aligned: &mut [[f64; 3]],
) -> Option<Yaw> {
    let s = sub(pose[l.left], pose[l.right]);
    let c = l.centre.of(pose);
    let h = (s[0] * s[0] + s[2] * s[2]).sqrt();
    if !(is_finite(c) && h.is_finite() && h > 1e-9 * norm(s)) {
        return None;
    }
    // theta = atan2(s_x, s_z); rotating by -theta needs only its cosine and sine.
    let yaw = Yaw {
        cos: s[2] / h,
        sin: s[0] / h,
    };
    for ((r, a), p) in rel.iter_mut().zip(aligned.iter_mut()).zip(pose) {
        let d = sub(*p, c);
        *r = d;
        *a = yaw.turn(d);
    }
    Some(yaw)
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
/// protocol's one scale per sequence is 30 / the median of the valid ones, and the `you2me`
/// protocol gives a person-centric prediction the median width of every frame as its size.
#[derive(Debug, Clone, Default)]
pub struct ShoulderWidths {
    widths: Vec<f64>,
    /// Every frame's width, confidence or not (NaN where a shoulder is missing).
    every_frame: Vec<f64>,
}

impl ShoulderWidths {
    /// Add frames of ground truth (with their confidence, where the capture has one).
    pub fn push(&mut self, capture: Capture, gt: &[ReleasedPose], confidence: Option<&[Vec<f64>]>) {
        for (f, pose) in gt.iter().enumerate() {
            self.push_frame(
                capture,
                pose,
                confidence.and_then(|c| c.get(f)).map(Vec::as_slice),
            );
        }
    }

    /// Add one frame of ground truth.
    pub fn push_frame(
        &mut self,
        capture: Capture,
        pose: &ReleasedPose,
        confidence: Option<&[f64]>,
    ) {
        let (left, right) = capture.joint_set().shoulders();
        if left < pose.len() && right < pose.len() {
            self.every_frame
                .push(shoulder_width(capture.joint_set(), pose));
        }
        if left < pose.len()
            && right < pose.len()
            && confidence.is_none_or(|c| left < c.len() && right < c.len())
            && joint_ok(pose, confidence, left)
            && joint_ok(pose, confidence, right)
        {
            self.widths.push(dist(pose[left], pose[right]));
        }
    }

    /// 30 / the median width.
    pub(crate) fn scale(&self) -> f64 {
        REFERENCE_SHOULDER_CM / median(self.widths.iter().copied())
    }

    /// The released size of a person-centric pose under the `you2me` protocol: the wearer's
    /// median shoulder width over every frame (1 when no frame has shoulders). The protocol's
    /// scale comes from the prediction's own shoulders, so this size cancels out of its numbers.
    pub fn person_centric_size(&self) -> f64 {
        let s = median(self.every_frame.iter().copied());
        if s.is_finite() && s > 0.0 {
            s
        } else {
            1.0
        }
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
    capture: Capture,
    k_scale: f64,
    /// The mean person-centric training pose a missing prediction is scored as.
    fallback: Option<PersonCentricPose>,
    /// Frames pushed so far (the 0-based index of the next one).
    f: usize,
    gt_rel: Vec<[f64; 3]>,
    gt_al: Vec<[f64; 3]>,
    /// The prediction in capture coordinates (person-centric ones mapped through the GT).
    pr_cap: Vec<[f64; 3]>,
    pr_rel: Vec<[f64; 3]>,
    pr_al: Vec<[f64; 3]>,
    /// `pr_rel` turned by the ground truth's yaw: the prediction in the GT's body frame.
    pr_gt: Vec<[f64; 3]>,
    // Joints in the GT body frame of the last three frames (NaN where invalid), for the
    // acceleration.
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
    predicted: u64,
    excluded: u64,
}

impl Scorer {
    /// `Err(why)` when the widths give no usable scale.
    pub(crate) fn new(
        capture: Capture,
        widths: &ShoulderWidths,
        fallback: Option<&PersonCentricPose>,
    ) -> Result<Scorer, String> {
        let l = layout(capture);
        let j = l.joints;
        let k_scale = widths.scale();
        if !(k_scale.is_finite() && k_scale > 0.0) {
            return Err(format!(
                "the clean protocol scales by the median ground-truth shoulder width, which is {} \
                 (no frame has valid, distinct shoulders)",
                REFERENCE_SHOULDER_CM / k_scale
            ));
        }
        if let Some(f) = fallback {
            if f.len() != j {
                return Err(format!(
                    "the fallback pose has {} joints, {capture} expects {j}",
                    f.len()
                ));
            }
        }
        let zeros = vec![[0.0; 3]; j];
        Ok(Scorer {
            l,
            capture,
            k_scale,
            fallback: fallback.cloned(),
            f: 0,
            gt_rel: zeros.clone(),
            gt_al: zeros.clone(),
            pr_cap: zeros.clone(),
            pr_rel: zeros.clone(),
            pr_al: zeros.clone(),
            pr_gt: zeros,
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
            predicted: 0,
            excluded: 0,
        })
    }

    /// Put `pose` into `pr_cap` in capture coordinates and align it; `false` when
    /// it is not usable: shoulders that cannot be aligned or, when `whole`, a joint that is not
    /// a finite number (a prediction is whole or missing; the fallback's never-seen joints are
    /// left out like invalid ones).
    fn place(&mut self, pose: PredictedPose<'_>, gt_frame: &BodyFrame, whole: bool) -> bool {
        if whole && !pose.points().iter().all(|p| is_finite(*p)) {
            return false;
        }
        match pose {
            PredictedPose::Capture(pose) => {
                for (c, p) in self.pr_cap.iter_mut().zip(pose) {
                    *c = *p;
                }
            }
            PredictedPose::PersonCentric(pose) => {
                for (c, p) in self.pr_cap.iter_mut().zip(pose) {
                    *c = gt_frame.invert(*p);
                }
            }
        }
        align(&self.l, &self.pr_cap, &mut self.pr_rel, &mut self.pr_al).is_some()
    }

    /// Score the next frame; its per-joint errors (cm, NaN where excluded) go to `errors`.
    /// `Err(why)` when the prediction is missing and there is no fallback pose to charge.
    pub(crate) fn push(
        &mut self,
        gt: &ReleasedPose,
        conf: Option<&[f64]>,
        pred: PredictedPose<'_>,
        errors: &mut Vec<f64>,
    ) -> Result<(), String> {
        let j = self.l.joints;
        let f = self.f;
        self.f += 1;
        let slot = f % 3;
        let gt_ok = |k: usize| joint_ok(gt, conf, k);
        let centre_ok = match self.l.centre {
            Centre::Joint(a) => gt_ok(a),
            Centre::Midpoint(a, b) => gt_ok(a) && gt_ok(b),
        };
        let truth = if gt_ok(self.l.left) && gt_ok(self.l.right) && centre_ok {
            align(&self.l, gt, &mut self.gt_rel, &mut self.gt_al)
                .and_then(|yaw| BodyFrame::of_pose(self.capture, gt).ok().map(|b| (yaw, b)))
        } else {
            None
        };
        let scored_joints = j - usize::from(self.l.origin.is_some());
        let Some((gt_yaw, gt_frame)) = truth else {
            self.excluded += scored_joints as u64;
            errors.extend(std::iter::repeat_n(f64::NAN, j));
            for k in 0..j {
                self.hist_gt[k][slot] = [f64::NAN; 3];
                self.hist_pr[k][slot] = [f64::NAN; 3];
            }
            return Ok(());
        };
        if self.place(pred, &gt_frame, true) {
            self.predicted += 1;
        } else {
            let Some(fallback) = self.fallback.take() else {
                return Err(format!(
                    "frame {}: no usable prediction (a joint is not a finite number, or the shoulders \
                     cannot be aligned), and no fallback pose to score it as (the training split has \
                     no {} sequence here)",
                    f + 1,
                    self.capture
                ));
            };
            let placed = self.place(PredictedPose::PersonCentric(&fallback), &gt_frame, false);
            self.fallback = Some(fallback);
            if !placed {
                return Err(format!(
                    "frame {}: the fallback pose cannot be aligned",
                    f + 1
                ));
            }
        }
        for (g, p) in self.pr_gt.iter_mut().zip(&self.pr_rel) {
            *g = gt_yaw.turn(*p);
        }
        self.score_joints(gt, conf, errors, slot);
        self.frames += 1;
        if f >= 2 {
            self.add_acceleration(f);
        }
        Ok(())
    }

    /// The per-joint errors of a frame whose ground truth and prediction are aligned.
    fn score_joints(
        &mut self,
        gt: &[[f64; 3]],
        conf: Option<&[f64]>,
        errors: &mut Vec<f64>,
        slot: usize,
    ) {
        let l = &self.l;
        let k_scale = self.k_scale;
        self.pa_x.clear();
        self.pa_y.clear();
        for k in 0..l.joints {
            let valid = Some(k) != l.origin && joint_ok(gt, conf, k) && is_finite(self.pr_cap[k]);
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
            // gt_al is the ground truth in its own body frame (up to a fixed proper rotation).
            self.mpjpe.add(dist(self.gt_al[k], self.pr_gt[k]) * k_scale);
            self.pa_x.push(self.pr_rel[k]);
            self.pa_y.push(self.gt_rel[k]);
            self.hist_gt[k][slot] = self.gt_al[k];
            self.hist_pr[k][slot] = self.pr_gt[k];
        }
        if let Some(e) = procrustes_mean_error(&self.pa_x, &self.pa_y) {
            self.pa.add(e * k_scale);
        }
    }

    /// The acceleration error of the frame before `f` (second differences over f-2, f-1, f).
    fn add_acceleration(&mut self, f: usize) {
        let (a, b, c) = ((f - 2) % 3, (f - 1) % 3, f % 3);
        for k in 0..self.l.joints {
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
                self.accel.add(e * self.k_scale);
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
            predicted: self.predicted,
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
