//! Normalised direct linear transform for a homography.

use crate::FeatureError;
use nalgebra::{DMatrix, Matrix3};

/// Hartley normalisation: centroid to the origin, mean distance sqrt(2).
fn normaliser(p: &[[f64; 2]]) -> Result<Matrix3<f64>, FeatureError> {
    let n = p.len() as f64;
    let cx = p.iter().map(|q| q[0]).sum::<f64>() / n;
    let cy = p.iter().map(|q| q[1]).sum::<f64>() / n;
    let d = p
        .iter()
        .map(|q| ((q[0] - cx).powi(2) + (q[1] - cy).powi(2)).sqrt())
        .sum::<f64>()
        / n;
    if !(d.is_finite() && d > 1e-12) {
        return Err(FeatureError::Degenerate("all points coincide".into()));
    }
    let s = std::f64::consts::SQRT_2 / d;
    Ok(Matrix3::new(
        s,
        0.0,
        -s * cx,
        0.0,
        s,
        -s * cy,
        0.0,
        0.0,
        1.0,
    ))
}

/// The homography mapping `src[i]` to `dst[i]` (least squares on the algebraic error after
/// Hartley normalisation of both point sets), divided by H11. Needs at least 4 pairs; the
/// system is padded with zero rows to at least 9 rows so the thin SVD keeps the null vector.
pub fn dlt_homography(src: &[[f64; 2]], dst: &[[f64; 2]]) -> Result<Matrix3<f64>, FeatureError> {
    if src.len() != dst.len() {
        return Err(FeatureError::Input(format!(
            "{} source points but {} targets",
            src.len(),
            dst.len()
        )));
    }
    if src.len() < 4 {
        return Err(FeatureError::Input(format!(
            "a homography needs at least 4 points, got {}",
            src.len()
        )));
    }
    if src
        .iter()
        .chain(dst)
        .any(|p| !(p[0].is_finite() && p[1].is_finite()))
    {
        return Err(FeatureError::Input("non-finite point".into()));
    }
    let t1 = normaliser(src)?;
    let t2 = normaliser(dst)?;
    let rows = (2 * src.len()).max(9);
    let mut a = DMatrix::<f64>::zeros(rows, 9);
    for (i, (p, q)) in src.iter().zip(dst).enumerate() {
        let x = t1[(0, 0)] * p[0] + t1[(0, 2)];
        let y = t1[(1, 1)] * p[1] + t1[(1, 2)];
        let u = t2[(0, 0)] * q[0] + t2[(0, 2)];
        let v = t2[(1, 1)] * q[1] + t2[(1, 2)];
        let r = 2 * i;
        let row1 = [-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u];
        let row2 = [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v];
        for c in 0..9 {
            a[(r, c)] = row1[c];
            a[(r + 1, c)] = row2[c];
        }
    }
    let svd = a.svd(false, true);
    let v_t = svd
        .v_t
        .ok_or_else(|| FeatureError::Degenerate("SVD did not return V".into()))?;
    let (k, _) =
        svd.singular_values
            .iter()
            .enumerate()
            .fold((0usize, f64::INFINITY), |best, (i, &s)| {
                if s < best.1 {
                    (i, s)
                } else {
                    best
                }
            });
    let h = v_t.row(k);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let t2_inv = t2
        .try_inverse()
        .ok_or_else(|| FeatureError::Degenerate("normaliser not invertible".into()))?;
    let hm = t2_inv * hn * t1;
    let h11 = hm[(0, 0)];
    if !(h11.is_finite() && h11.abs() > 1e-12 * hm.abs().max()) {
        return Err(FeatureError::Degenerate(format!("H11 = {h11:e}")));
    }
    let out = hm / h11;
    if out.iter().any(|x| !x.is_finite()) {
        return Err(FeatureError::Degenerate("non-finite result".into()));
    }
    Ok(out)
}

/// Apply a homography to a point.
pub fn apply(h: &Matrix3<f64>, p: [f64; 2]) -> [f64; 2] {
    let w = h[(2, 0)] * p[0] + h[(2, 1)] * p[1] + h[(2, 2)];
    [
        (h[(0, 0)] * p[0] + h[(0, 1)] * p[1] + h[(0, 2)]) / w,
        (h[(1, 0)] * p[0] + h[(1, 1)] * p[1] + h[(1, 2)]) / w,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn truth() -> Matrix3<f64> {
        Matrix3::new(1.0, 0.02, -1.3, -0.015, 1.01, 0.7, 1e-4, -2e-4, 1.0)
    }

    fn check(src: &[[f64; 2]]) {
        let h = truth();
        let dst: Vec<[f64; 2]> = src.iter().map(|&p| apply(&h, p)).collect();
        let est = dlt_homography(src, &dst).unwrap();
        let err = (est - h).abs().max();
        assert!(err < 1e-9, "max |H - H_true| = {err:e}");
    }

    #[test]
    fn recovers_an_exact_homography_from_the_grid() {
        let mut src = Vec::new();
        for y in (9..=89).step_by(5) {
            for x in (9..=89).step_by(5) {
                src.push([x as f64, y as f64]);
            }
        }
        check(&src);
    }

    #[test]
    fn recovers_an_exact_homography_from_exactly_four_points() {
        check(&[[9.0, 9.0], [89.0, 12.0], [85.0, 88.0], [11.0, 80.0]]);
        check(&[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]);
    }

    #[test]
    fn bad_inputs_are_errors() {
        assert!(dlt_homography(&[[0.0, 0.0]; 3], &[[0.0, 0.0]; 3]).is_err());
        assert!(dlt_homography(&[[1.0, 1.0]; 5], &[[1.0, 1.0]; 5]).is_err());
        assert!(dlt_homography(&[[0.0, 0.0]; 4], &[[0.0, 0.0]; 5]).is_err());
        assert!(dlt_homography(
            &[[f64::NAN, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]],
            &[[0.0, 0.0]; 4]
        )
        .is_err());
    }
}
