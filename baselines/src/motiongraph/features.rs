//! The feature space: standardised, projected homography motion statistics and scene rows.

use super::*;

/// Standardisation and projection of the homography features.
#[derive(Debug, Clone)]
pub(crate) struct FeatureSpace {
    pub(crate) m_mean: Vec<f64>,
    /// 0 where the training value was constant (H11 = 1, for example).
    pub(crate) m_inv: Vec<f64>,
    pub(crate) window: usize,
    pub(crate) pca_mean: Vec<f64>,
    pub(crate) pca_axes: Vec<f64>,
    pub(crate) d: usize,
}

/// Check a sequence's homography stack: one 135-vector per frame.
pub(crate) fn check_homography(seq: &SequenceData) -> Result<(), MethodError> {
    let name = &seq.meta.sequence;
    if seq.homography.len() != seq.frames() {
        return Err(MethodError::sequence(
            name,
            format!(
                "{} homography stacks for {} frames",
                seq.homography.len(),
                seq.frames()
            ),
        ));
    }
    if let Some(i) = seq.homography.iter().position(|h| h.len() != M_DIM) {
        return Err(MethodError::frame(
            name,
            i,
            format!(
                "homography stack has {} values, expected {M_DIM}",
                seq.homography[i].len()
            ),
        ));
    }
    Ok(())
}

/// Per-row sums of a `t x dim` matrix as prefix sums, `(t + 1) x dim`.
pub(crate) fn prefix(x: &[f64], t: usize, dim: usize, square: bool) -> Vec<f64> {
    let mut p = vec![0.0; (t + 1) * dim];
    for i in 0..t {
        for d in 0..dim {
            let v = x[i * dim + d];
            p[(i + 1) * dim + d] = p[i * dim + d] + if square { v * v } else { v };
        }
    }
    p
}

/// Window [t - w, t + w] clipped to the sequence.
pub(crate) fn window_bounds(i: usize, t: usize, w: usize) -> (usize, usize) {
    (i.saturating_sub(w), (i + w + 1).min(t))
}

impl FeatureSpace {
    pub(crate) fn standardise(&self, seq: &SequenceData) -> Vec<f64> {
        seq.homography
            .iter()
            .flat_map(|h| self.standardise_row(h))
            .collect()
    }

    /// One frame's standardised homography numbers (0 for a non-finite one).
    pub(crate) fn standardise_row(&self, h: &[f64]) -> Vec<f64> {
        h.iter()
            .zip(&self.m_mean)
            .zip(&self.m_inv)
            .map(|((&v, &m), &inv)| {
                if v.is_finite() {
                    ((v - m) * inv).clamp(-Z_CLAMP, Z_CLAMP)
                } else {
                    0.0
                }
            })
            .collect()
    }

    /// The 270-number row of frame `i`: z_i and its window mean.
    pub(crate) fn raw_row(&self, z: &[f64], pre: &[f64], t: usize, i: usize, out: &mut [f64]) {
        out[..M_DIM].copy_from_slice(&z[i * M_DIM..(i + 1) * M_DIM]);
        let (a, b) = window_bounds(i, t, self.window);
        let inv = 1.0 / (b - a) as f64;
        for d in 0..M_DIM {
            out[M_DIM + d] = (pre[b * M_DIM + d] - pre[a * M_DIM + d]) * inv;
        }
    }

    /// Projected features, `t x d`.
    pub(crate) fn project(&self, z: &[f64], t: usize) -> Vec<f64> {
        let pre = prefix(z, t, M_DIM, false);
        let d = self.d;
        let mut y = vec![0.0; t * d];
        y.par_chunks_mut(d.max(1)).enumerate().for_each(|(i, out)| {
            let mut row = vec![0.0; 2 * M_DIM];
            self.raw_row(z, &pre, t, i, &mut row);
            Pca::project_into(&self.pca_mean, &self.pca_axes, d, &row, out);
        });
        y
    }
}

/// Long-window mean and mean square of the projected features, `t x 2d`.
pub(crate) fn motion_stats(y: &[f64], t: usize, d: usize, w: usize) -> Vec<f64> {
    let p1 = prefix(y, t, d, false);
    let p2 = prefix(y, t, d, true);
    let mut s = vec![0.0; t * 2 * d];
    for i in 0..t {
        let (a, b) = window_bounds(i, t, w);
        let inv = 1.0 / (b - a) as f64;
        for k in 0..d {
            s[i * 2 * d + k] = (p1[b * d + k] - p1[a * d + k]) * inv;
            s[i * 2 * d + d + k] = (p2[b * d + k] - p2[a * d + k]) * inv;
        }
    }
    s
}

/// The scene features of a sequence as `t x dim` f64, if it has them at that dimension.
pub(crate) fn scene_rows(seq: &SequenceData, dim: usize) -> Option<Vec<f64>> {
    let scene = seq.scene.as_ref()?;
    if scene.len() != seq.frames() || scene.iter().any(|s| s.len() != dim) {
        return None;
    }
    Some(
        scene
            .iter()
            .flat_map(|s| s.iter().map(|&v| v as f64))
            .collect(),
    )
}
