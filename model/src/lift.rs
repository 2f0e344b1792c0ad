//! A linear lifter from the interactee's 2D keypoints to its 3D pose, the o_t of
//! `ot_input: openpose_lifted`.
//!
//! Why: the raw keypoints (the paper's o_t) move with the chest camera's own turning and
//! leaning, and even centred on the interactee's neck they depend on the viewing angle, which
//! is the wearer's own chest pose. On coupling-0 synthetic data that view alone lowered the
//! error (issue 7), so no keypoint input could pass the control: the gap had to vanish there.
//! The interactee's person-centric 3D pose does not depend on the view, and as o_t it helps on
//! coupled data only. The lifter estimates it from the keypoints: a ridge regression, fitted on
//! the training split's frames (whose interactee ground truth the dataset has), to the 3J
//! coordinates that `ot_input: gt3d` uses. Test frames need only their keypoints. It is fitted
//! to predict a quantity the view does not change, so what of the view it passes on is only its
//! error, and its input is made free of the view first: the keypoints in the interactee's own
//! torso frame ([`torso_frame_keypoints`]).

use crate::openpose::{keypoint as point, OPENPOSE_DIM};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// Features per frame: 50 torso-frame coordinates and 25 visibility flags.
pub const FEATURES: usize = OPENPOSE_DIM + OPENPOSE_DIM / 2;

/// Ridge penalty per training frame on the standardised features (each of whose squares sums
/// to the frame count): small enough to leave well-determined directions alone, large enough
/// that a feature the training frames never vary gets a zero weight instead of a singular
/// system.
const RIDGE: f64 = 1e-3;

/// The fitted lifter, saved with the model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Lifter {
    /// Output numbers per frame (3J).
    pub outputs: usize,
    /// Each feature's training mean and deviation: the fit is on standardised features, so
    /// one ridge penalty suits coordinates, flags and products alike.
    pub feature_mean: Vec<f64>,
    pub feature_scale: Vec<f64>,
    /// (FEATURES + 1) x outputs, row-major, on standardised features; the last row is the
    /// intercept.
    pub weights: Vec<f64>,
    /// Training frames with a detection and a defined 3D pose that the fit used.
    pub frames: usize,
    /// Mean squared error per output number on those frames (squared person-centric units).
    pub train_mse: f64,
    /// The targets' variance per output number on those frames, averaged (the error of
    /// predicting every frame by the mean): 1 - train_mse / target_var is the share explained.
    pub target_var: f64,
}

/// BODY_25 indices of the torso frame's points.
const NECK: usize = 1;
const R_SHOULDER: usize = 2;
const L_SHOULDER: usize = 5;
const MID_HIP: usize = 8;
/// Smallest |det| of the torso frame (image fractions squared): below it the shoulders and
/// the spine are (nearly) parallel or a point, and the frame sets no shape.
const MIN_TORSO_DET: f64 = 1e-6;

/// The keypoints in the interactee's torso frame: relative to the neck, in the basis of the
/// shoulder axis (right to left shoulder) and the spine (neck to mid-hip), so that the torso
/// always maps to the same unit square. That frame absorbs everything an affine map of the
/// image does to the person: where it appears, its size, the camera's roll, and to first
/// order the foreshortening as the camera pitches and turns. Those are how the chest camera
/// is turned and leaned, i.e. the wearer's own pose, which o_t must not carry (issue 7: with
/// the keypoints merely centred and scaled, a first lifter kept a third of its coupling-1
/// gain at coupling 0). What is left is the arms', legs' and head's articulation against the
/// torso. `None` without the neck, both shoulders and the mid-hip, or with a degenerate torso.
pub fn torso_frame_keypoints(raw: &[f64]) -> Option<Vec<f64>> {
    let neck = point(raw, NECK)?;
    let (r, l, hip) = (
        point(raw, R_SHOULDER)?,
        point(raw, L_SHOULDER)?,
        point(raw, MID_HIP)?,
    );
    let u = [l[0] - r[0], l[1] - r[1]];
    let v = [hip[0] - neck[0], hip[1] - neck[1]];
    let det = u[0] * v[1] - u[1] * v[0];
    if det.abs() < MIN_TORSO_DET {
        return None;
    }
    // p = neck + a u + b v  =>  (a, b) = [u v]^-1 (p - neck)
    let mut out = vec![0.0; OPENPOSE_DIM];
    for k in 0..OPENPOSE_DIM / 2 {
        if let Some(p) = point(raw, k) {
            let d = [p[0] - neck[0], p[1] - neck[1]];
            out[2 * k] = (v[1] * d[0] - v[0] * d[1]) / det;
            out[2 * k + 1] = (u[0] * d[1] - u[1] * d[0]) / det;
        }
    }
    Some(out)
}

/// The lifter's features of one raw OpenPose o_t row (50 numbers, 0 for a missed joint): the
/// torso-frame keypoints and a visibility flag per keypoint; `None` without a usable torso.
pub fn features(raw: &[f64]) -> Option<Vec<f64>> {
    let mut f = torso_frame_keypoints(raw)?;
    f.extend((0..OPENPOSE_DIM / 2).map(|k| if point(raw, k).is_some() { 1.0 } else { 0.0 }));
    Some(f)
}

impl Lifter {
    /// Fit on (raw OpenPose row, 3D target row) pairs; frames without a detection or with a
    /// non-finite target are skipped. Errors when fewer frames than features remain.
    pub fn fit<'a>(
        pairs: impl Iterator<Item = (&'a [f64], &'a [f64])>,
        outputs: usize,
    ) -> Result<Lifter, String> {
        let p = FEATURES + 1;
        let mut used: Vec<(Vec<f64>, Vec<f64>)> = Vec::new();
        for (raw, target) in pairs {
            if target.len() != outputs || !target.iter().all(|v| v.is_finite()) {
                continue;
            }
            if let Some(f) = features(raw) {
                used.push((f, target.to_vec()));
            }
        }
        if used.len() < p {
            return Err(format!(
                "{} training frames have a detection and a 3D pose; the lifter needs at least {p}",
                used.len()
            ));
        }
        let n = used.len() as f64;
        let feature_mean: Vec<f64> = (0..FEATURES)
            .map(|i| used.iter().map(|(f, _)| f[i]).sum::<f64>() / n)
            .collect();
        let feature_scale: Vec<f64> = (0..FEATURES)
            .map(|i| {
                let var = used
                    .iter()
                    .map(|(f, _)| (f[i] - feature_mean[i]).powi(2))
                    .sum::<f64>()
                    / n;
                // a feature constant over the training frames carries nothing: weight 0 by ridge
                if var.sqrt() > 1e-9 {
                    var.sqrt()
                } else {
                    1.0
                }
            })
            .collect();
        let mut lifter = Lifter {
            outputs,
            feature_mean,
            feature_scale,
            weights: Vec::new(),
            frames: used.len(),
            train_mse: 0.0,
            target_var: 0.0,
        };
        let mut gram = DMatrix::<f64>::zeros(p, p);
        let mut cross = DMatrix::<f64>::zeros(p, outputs);
        let mut z = vec![0.0; p];
        for (f, target) in &used {
            lifter.standardise_into(f, &mut z);
            for i in 0..p {
                for j in i..p {
                    gram[(i, j)] += z[i] * z[j];
                }
                for (o, &t) in target.iter().enumerate() {
                    cross[(i, o)] += z[i] * t;
                }
            }
        }
        for i in 0..p {
            for j in 0..i {
                gram[(i, j)] = gram[(j, i)];
            }
        }
        // standardised features: every diagonal entry is n (0 for a constant one)
        for i in 0..FEATURES {
            gram[(i, i)] += RIDGE * n;
        }
        let chol = gram
            .cholesky()
            .ok_or("the lifter's normal equations are not positive definite")?;
        let w = chol.solve(&cross);
        lifter.weights = (0..p)
            .flat_map(|i| (0..outputs).map(move |o| (i, o)))
            .map(|(i, o)| w[(i, o)])
            .collect();
        let se: f64 = used
            .iter()
            .map(|(f, t)| {
                lifter
                    .apply_features(f)
                    .iter()
                    .zip(t)
                    .map(|(a, b)| (a - b).powi(2))
                    .sum::<f64>()
            })
            .sum();
        lifter.train_mse = se / (n * outputs as f64);
        let var: f64 = (0..outputs)
            .map(|o| {
                let mean = used.iter().map(|(_, t)| t[o]).sum::<f64>() / n;
                used.iter().map(|(_, t)| (t[o] - mean).powi(2)).sum::<f64>() / n
            })
            .sum();
        lifter.target_var = var / outputs as f64;
        Ok(lifter)
    }

    /// The standardised features and the intercept's 1, into `z` [FEATURES + 1].
    fn standardise_into(&self, f: &[f64], z: &mut [f64]) {
        for (i, zi) in z.iter_mut().enumerate().take(FEATURES) {
            *zi = (f[i] - self.feature_mean[i]) / self.feature_scale[i];
        }
        z[FEATURES] = 1.0;
    }

    /// The lifted pose from raw features.
    fn apply_features(&self, f: &[f64]) -> Vec<f64> {
        let o = self.outputs;
        let mut z = vec![0.0; FEATURES + 1];
        self.standardise_into(f, &mut z);
        let mut out = vec![0.0; o];
        for (i, &x) in z.iter().enumerate() {
            for (v, w) in out.iter_mut().zip(&self.weights[i * o..(i + 1) * o]) {
                *v += x * w;
            }
        }
        out
    }

    /// The lifted 3D pose of one raw OpenPose row; NaN (unknown, which the standardisation maps
    /// to the training mean) without a detection.
    pub fn apply(&self, raw: &[f64]) -> Vec<f64> {
        match features(raw) {
            Some(f) => self.apply_features(&f),
            None => vec![f64::NAN; self.outputs],
        }
    }

    /// Whether the saved weights fit the sizes (a hand-edited or truncated model file).
    pub fn is_consistent(&self) -> bool {
        self.outputs > 0
            && self.weights.len() == (FEATURES + 1) * self.outputs
            && self.feature_mean.len() == FEATURES
            && self.feature_scale.len() == FEATURES
            && self
                .weights
                .iter()
                .chain(&self.feature_mean)
                .all(|w| w.is_finite())
            && self.feature_scale.iter().all(|s| s.is_finite() && *s > 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A raw row with keypoint k at `pts[k]` (None = missed).
    fn row(pts: &[Option<[f64; 2]>]) -> Vec<f64> {
        let mut r = vec![0.0; OPENPOSE_DIM];
        for (k, p) in pts.iter().enumerate() {
            if let Some([x, y]) = p {
                r[2 * k] = *x;
                r[2 * k + 1] = *y;
            }
        }
        r
    }

    #[test]
    fn a_linear_target_is_recovered_wherever_the_person_stands() {
        // the target is a linear function of the wrist's offset from the neck in torso units;
        // the person appears at different image positions and sizes
        let mut pairs = Vec::new();
        for i in 0..400 {
            let a = (i as f64 * 0.37).sin() * 0.8;
            let b = (i as f64 * 0.23).cos() * 0.6;
            let (cx, cy, s) = (
                0.3 + 0.4 * ((i * 7 % 11) as f64 / 11.0),
                0.4 + 0.2 * ((i * 3 % 5) as f64 / 5.0),
                0.1 + 0.1 * ((i % 4) as f64 / 4.0),
            );
            let mut pts = vec![None; 25];
            pts[1] = Some([cx, cy]);
            pts[2] = Some([cx - 0.3 * s, cy]);
            pts[5] = Some([cx + 0.3 * s, cy]);
            pts[8] = Some([cx, cy + s]);
            pts[4] = Some([cx + a * s, cy + b * s]);
            // a keypoint missed now and then
            pts[7] = (i % 3 != 0).then_some([cx - 0.5 * s, cy + 0.2 * s]);
            pairs.push((row(&pts), vec![2.0 * a - b, 0.5 + b, 1.0]));
        }
        let lifter =
            Lifter::fit(pairs.iter().map(|(r, t)| (r.as_slice(), t.as_slice())), 3).unwrap();
        assert_eq!(lifter.frames, 400);
        assert!(lifter.is_consistent());
        assert!(lifter.train_mse < 1e-4, "train mse {}", lifter.train_mse);
        assert!(
            lifter.target_var > 100.0 * lifter.train_mse,
            "explained share: mse {} of variance {}",
            lifter.train_mse,
            lifter.target_var
        );
        for (r, t) in pairs.iter().step_by(37) {
            let y = lifter.apply(r);
            for (a, b) in y.iter().zip(t) {
                assert!((a - b).abs() < 0.03, "{y:?} vs {t:?}");
            }
        }
        // no neck: no detection to lift
        assert!(lifter
            .apply(&vec![0.0; OPENPOSE_DIM])
            .iter()
            .all(|v| v.is_nan()));
    }

    #[test]
    fn the_torso_frame_undoes_any_affine_map_of_the_image() {
        let pts: Vec<Option<[f64; 2]>> = (0..25)
            .map(|k| {
                (k % 7 != 3).then(|| {
                    [
                        0.4 + 0.013 * k as f64 + 0.002 * (k * k % 5) as f64,
                        0.3 + 0.021 * (k * 3 % 11) as f64,
                    ]
                })
            })
            .collect();
        let base = torso_frame_keypoints(&row(&pts)).unwrap();
        // the torso maps to the unit square's corners
        assert!(base[2 * NECK].abs() < 1e-12 && base[2 * NECK + 1].abs() < 1e-12);
        assert!((base[2 * MID_HIP + 1] - 1.0).abs() < 1e-12 && base[2 * MID_HIP].abs() < 1e-12);
        assert!((base[2 * L_SHOULDER] - base[2 * R_SHOULDER] - 1.0).abs() < 1e-12);
        // rotated, sheared, scaled unevenly and moved: the same numbers
        let (a, b, c, d, tx, ty) = (
            0.8 * 0.3f64.cos(),
            -0.5 * 0.3f64.sin() + 0.1,
            0.8 * 0.3f64.sin(),
            0.5 * 0.3f64.cos(),
            0.07,
            -0.04,
        );
        let moved: Vec<Option<[f64; 2]>> = pts
            .iter()
            .map(|p| p.map(|[x, y]| [a * x + b * y + tx, c * x + d * y + ty]))
            .collect();
        let again = torso_frame_keypoints(&row(&moved)).unwrap();
        for (k, (x, y)) in base.iter().zip(&again).enumerate() {
            assert!((x - y).abs() < 1e-9, "value {k}: {x} vs {y}");
        }
        // a missed keypoint stays 0; no shoulder, no frame
        assert_eq!(&base[6..8], &[0.0, 0.0]);
        let mut no_shoulder = pts.clone();
        no_shoulder[L_SHOULDER] = None;
        assert!(torso_frame_keypoints(&row(&no_shoulder)).is_none());
    }

    #[test]
    fn too_few_frames_are_an_error() {
        let r = row(&[
            None,
            Some([0.5, 0.4]),
            None,
            None,
            None,
            None,
            None,
            None,
            Some([0.5, 0.6]),
        ]);
        let t = vec![0.0; 3];
        let err =
            Lifter::fit(std::iter::repeat_n((r.as_slice(), t.as_slice()), 10), 3).unwrap_err();
        assert!(err.contains("at least"), "{err}");
    }
}
