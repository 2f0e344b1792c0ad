//! Small 3D helpers shared by the protocols.

use nalgebra::{Matrix3, Vector3};

#[inline]
pub(crate) fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline]
pub(crate) fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

#[inline]
pub(crate) fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    norm(sub(a, b))
}

#[inline]
pub(crate) fn is_finite(a: [f64; 3]) -> bool {
    a[0].is_finite() && a[1].is_finite() && a[2].is_finite()
}

#[inline]
pub(crate) fn midpoint(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        (a[0] + b[0]) / 2.0,
        (a[1] + b[1]) / 2.0,
        (a[2] + b[2]) / 2.0,
    ]
}

/// The body centre both protocols put at the origin.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Centre {
    /// A joint (Kinect SpineMid).
    Joint(usize),
    /// The midpoint of two joints (Panoptic Neck and BodyCenter: there is no SpineMid).
    Midpoint(usize, usize),
}

impl Centre {
    #[inline]
    pub(crate) fn of(self, pose: &[[f64; 3]]) -> [f64; 3] {
        match self {
            Centre::Joint(j) => pose[j],
            Centre::Midpoint(a, b) => midpoint(pose[a], pose[b]),
        }
    }
}

/// Mean distance between `y` and the least-squares similarity transform (rotation, uniform
/// scale, translation) of `x` onto it: the per-frame alignment of PA-MPJPE.
///
/// The rotation is proper (a reflection would fit a mirrored prediction perfectly, which is
/// not a correct pose): with `H = sum x_c y_c^T = U S V^T`, `R = V D U^T` where `D` flips the
/// axis of the smallest singular value when `det(V U^T) < 0` (Umeyama 1991).
/// `None` when the points are fewer than 3 or the SVD does not converge.
pub(crate) fn procrustes_mean_error(x: &[[f64; 3]], y: &[[f64; 3]]) -> Option<f64> {
    let n = x.len();
    if n < 3 || y.len() != n {
        return None;
    }
    let inv = 1.0 / n as f64;
    let mut mx = Vector3::zeros();
    let mut my = Vector3::zeros();
    for (a, b) in x.iter().zip(y) {
        mx += Vector3::from(*a);
        my += Vector3::from(*b);
    }
    mx *= inv;
    my *= inv;
    let mut h = Matrix3::zeros();
    let mut var_x = 0.0;
    for (a, b) in x.iter().zip(y) {
        let xc = Vector3::from(*a) - mx;
        let yc = Vector3::from(*b) - my;
        h += xc * yc.transpose();
        var_x += xc.norm_squared();
    }
    // Huge but finite coordinates can overflow here; such a frame has no alignment.
    if !(var_x.is_finite() && h.iter().all(|v| v.is_finite())) {
        return None;
    }
    if var_x <= 0.0 {
        // All predicted joints coincide: the best similarity collapses them onto the
        // ground-truth centroid.
        return Some(
            y.iter()
                .map(|b| (Vector3::from(*b) - my).norm())
                .sum::<f64>()
                * inv,
        );
    }
    // Sorted singular values, so the last one is the smallest.
    let svd = h.try_svd(true, true, f64::EPSILON, 10_000)?;
    let u = svd.u?;
    let v = svd.v_t?.transpose();
    let sign = if (v * u.transpose()).determinant() < 0.0 {
        -1.0
    } else {
        1.0
    };
    let d = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, sign));
    let r = v * d * u.transpose();
    let sv = svd.singular_values;
    let s = (sv[0] + sv[1] + sign * sv[2]) / var_x;
    let mut total = 0.0;
    for (a, b) in x.iter().zip(y) {
        let xc = Vector3::from(*a) - mx;
        let yc = Vector3::from(*b) - my;
        total += (s * (r * xc) - yc).norm();
    }
    Some(total * inv)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud() -> Vec<[f64; 3]> {
        vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.2, -0.3],
            [0.1, 1.5, 0.4],
            [-0.7, 0.3, 1.1],
            [0.5, -0.9, 0.2],
        ]
    }

    #[test]
    fn procrustes_removes_similarity_but_not_reflection() {
        let y = cloud();
        // x = 2.5 * R * y + t, R a rotation about an oblique axis
        let r = nalgebra::Rotation3::from_axis_angle(
            &nalgebra::Unit::new_normalize(Vector3::new(1.0, 2.0, -0.5)),
            1.1,
        );
        let x: Vec<[f64; 3]> = y
            .iter()
            .map(|p| {
                let q = 2.5 * (r * Vector3::from(*p)) + Vector3::new(3.0, -1.0, 0.5);
                [q[0], q[1], q[2]]
            })
            .collect();
        assert!(procrustes_mean_error(&x, &y).unwrap() < 1e-9);
        // a mirrored cloud cannot be fitted by a proper rotation
        let mirrored: Vec<[f64; 3]> = y.iter().map(|p| [-p[0], p[1], p[2]]).collect();
        assert!(procrustes_mean_error(&mirrored, &y).unwrap() > 0.1);
        assert!(procrustes_mean_error(&x[..2], &y[..2]).is_none());
    }
}
