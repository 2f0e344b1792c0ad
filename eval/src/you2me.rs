//! The `you2me` protocol: a bug-compatible reproduction of the original `calc_error.m` /
//! `trans_pose.m` (official-protocol.md, dataset-formats.md §4) for Kinect, and its documented
//! analogue for Panoptic.
//!
//! The quirks are deliberate and must stay: the sign-less `acos` yaw, the hard-coded 3.14159,
//! the scale from the *prediction's last* frame, NaN poisoning of per-joint totals while NaN
//! frames are skipped in `all`, and the divisors 25 / 15 / 9 (SpineMid, always 0, is counted).

use crate::geometry::{dist, Centre};
use crate::score::SequenceScore;
use you2me_core::frame::REFERENCE_SHOULDER_CM;
use you2me_core::skeleton::{kinect, panoptic};
use you2me_core::{Capture, ReleasedPose};

/// The facing flip of `trans_pose.m` rotates by this literal, not by pi.
#[allow(clippy::approx_constant)] // the script's literal, reproduced exactly
pub const FLIP_ANGLE: f64 = 3.14159;

/// Joint roles of `trans_pose` for one capture (0-based indices).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Layout {
    pub joints: usize,
    pub shoulder_right: usize,
    pub shoulder_left: usize,
    pub centre: Centre,
    pub tip_left: usize,
    pub tip_right: usize,
    /// Panoptic is right-handed with y down; the analogue first turns it upright by half a
    /// turn about x, (x, y, z) -> (x, -y, -z), so that +y is up as for Kinect. Negating y
    /// alone would mirror the body (its left and right swap relative to its front), and step
    /// 4's hand test would then turn every correctly facing person around.
    pub turn_upright: bool,
    pub upper: &'static [usize],
    pub lower: &'static [usize],
    pub div_all: f64,
    pub div_upper: f64,
    pub div_lower: f64,
}

pub(crate) fn layout(capture: Capture) -> Layout {
    match capture {
        Capture::Kinect => Layout {
            joints: 25,
            shoulder_right: kinect::SHOULDER_RIGHT,
            shoulder_left: kinect::SHOULDER_LEFT,
            centre: Centre::Joint(kinect::SPINE_MID),
            tip_left: kinect::HAND_TIP_LEFT,
            tip_right: kinect::HAND_TIP_RIGHT,
            turn_upright: false,
            upper: &kinect::UPPER,
            lower: &kinect::LOWER,
            // calc_error.m: 25 for all, 15 for the 16 upper joints (one is SpineMid), 9.
            div_all: 25.0,
            div_upper: 15.0,
            div_lower: 9.0,
        },
        Capture::Panoptic => Layout {
            joints: 19,
            shoulder_right: panoptic::R_SHOULDER,
            shoulder_left: panoptic::L_SHOULDER,
            centre: Centre::Midpoint(panoptic::NECK, panoptic::BODY_CENTER),
            tip_left: panoptic::L_WRIST,
            tip_right: panoptic::R_WRIST,
            turn_upright: true,
            upper: &panoptic::UPPER,
            lower: &panoptic::LOWER,
            // The origin is not a joint, so every divisor is the joint count.
            div_all: 19.0,
            div_upper: 12.0,
            div_lower: 7.0,
        },
    }
}

/// Rotation about +y with rows (cos a, 0, sin a), (0, 1, 0), (-sin a, 0, cos a).
#[inline]
fn rotate_y(pose: &mut [[f64; 3]], a: f64) {
    let (s, c) = a.sin_cos();
    for p in pose.iter_mut() {
        let (x, z) = (p[0], p[2]);
        p[0] = c * x + s * z;
        p[2] = -s * x + c * z;
    }
}

#[inline]
fn translate(pose: &mut [[f64; 3]], o: [f64; 3]) {
    for p in pose.iter_mut() {
        p[0] -= o[0];
        p[1] -= o[1];
        p[2] -= o[2];
    }
}

/// `trans_pose.m`, step by step, into `out` (same length as `pose`).
pub(crate) fn trans_pose(l: &Layout, pose: &[[f64; 3]], out: &mut [[f64; 3]]) {
    for (o, p) in out.iter_mut().zip(pose) {
        *o = if l.turn_upright {
            you2me_core::pose::panoptic_upright(*p)
        } else {
            *p
        };
    }
    // 1. ShoulderRight to the origin.
    let sr = out[l.shoulder_right];
    translate(out, sr);
    // 2. alpha = -acos(u . (0,0,1)) with u the normalised xz projection of ShoulderLeft.
    //    No sign: the shoulder line only lands on +z when u has x >= 0 (the quirk).
    let sl = out[l.shoulder_left];
    let n = (sl[0] * sl[0] + sl[2] * sl[2]).sqrt();
    // MATLAB's acos of 1 + 1 ulp is a complex number whose real rotation is the identity;
    // clamping gives the same pose instead of NaN. NaN (zero-length u) stays NaN, as there.
    let cos_u = (sl[2] / n).clamp(-1.0, 1.0);
    rotate_y(out, -cos_u.acos());
    // 3. SpineMid (Panoptic: mid Neck/BodyCenter) to the origin.
    let c = l.centre.of(out);
    translate(out, c);
    // 4. Hands in front (both tips at x > 0): turn around by 3.14159 and re-centre.
    if out[l.tip_left][0] > 0.0 && out[l.tip_right][0] > 0.0 {
        rotate_y(out, FLIP_ANGLE);
        let c = l.centre.of(out);
        translate(out, c);
    }
}

/// `calc_error.m` over one sequence, fed frame by frame. The scale comes from the last
/// predicted frame, so the per-frame distances are handed out unscaled and multiplied by
/// [`Scorer::scale`] afterwards (`d * r`, the same product the script forms).
pub(crate) struct Scorer {
    l: Layout,
    g: Vec<[f64; 3]>,
    p: Vec<[f64; 3]>,
    totals: Vec<f64>,
    frame_sums: f64,
    nan_frames: u64,
    n: u64,
    /// Frames whose prediction is a finite number for every joint.
    predicted: u64,
    /// The raw shoulders of the latest predicted frame.
    last_width: f64,
}

impl Scorer {
    pub(crate) fn new(capture: Capture) -> Scorer {
        let l = layout(capture);
        let j = l.joints;
        Scorer {
            l,
            g: vec![[0.0; 3]; j],
            p: vec![[0.0; 3]; j],
            totals: vec![0.0; j],
            frame_sums: 0.0,
            nan_frames: 0,
            n: 0,
            predicted: 0,
            last_width: f64::NAN,
        }
    }

    /// Score the next frame; its per-joint distances (unscaled) go to `distances`.
    pub(crate) fn push(
        &mut self,
        gt: &ReleasedPose,
        pred: &ReleasedPose,
        distances: &mut Vec<f64>,
    ) {
        let l = &self.l;
        trans_pose(l, gt, &mut self.g);
        trans_pose(l, pred, &mut self.p);
        self.last_width = dist(pred[l.shoulder_right], pred[l.shoulder_left]);
        if pred.iter().all(|p| p.iter().all(|v| v.is_finite())) {
            self.predicted += 1;
        }
        let mut sum = 0.0;
        for k in 0..l.joints {
            let d = dist(self.g[k], self.p[k]);
            // Per-joint totals are updated before the NaN test: a NaN poisons the total.
            self.totals[k] += d;
            sum += d;
            distances.push(d);
        }
        if sum.is_nan() {
            self.nan_frames += 1;
        } else {
            self.frame_sums += sum;
        }
        self.n += 1;
    }

    /// r = 30 / |ShoulderRight - ShoulderLeft| of the last *predicted* frame, raw; `Err(why)`
    /// when that frame has no usable shoulders.
    pub(crate) fn scale(&self) -> Result<f64, String> {
        let r = REFERENCE_SHOULDER_CM / self.last_width;
        if !r.is_finite() || r <= 0.0 {
            return Err(format!(
                "frame {}: the you2me protocol takes its scale from the shoulders of the last predicted \
                 frame, which are missing or coincide (width {})",
                self.n, self.last_width
            ));
        }
        Ok(r)
    }

    /// The sequence's numbers, errors left out (see [`Scorer::scale`]).
    pub(crate) fn finish(self) -> Result<SequenceScore, String> {
        let r = self.scale()?;
        let l = &self.l;
        let nf = self.n as f64;
        let all = self.frame_sums / (nf - self.nan_frames as f64) * r / l.div_all;
        let upper = l.upper.iter().map(|&k| self.totals[k]).sum::<f64>() * r / l.div_upper / nf;
        let lower = l.lower.iter().map(|&k| self.totals[k]).sum::<f64>() * r / l.div_lower / nf;
        Ok(SequenceScore {
            frames: self.n,
            predicted: self.predicted,
            excluded: self.nan_frames,
            upper,
            lower,
            all,
            mpjpe: f64::NAN,
            pa_mpjpe: f64::NAN,
            accel: f64::NAN,
            per_joint: self.totals.iter().map(|t| t * r / nf).collect(),
            per_joint_weight: vec![nf; l.joints],
        })
    }
}
