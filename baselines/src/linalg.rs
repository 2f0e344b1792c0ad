//! Small numeric helpers shared by the methods. Sums run in a fixed order so that every result
//! is bit-identical from run to run, whatever the thread count.

/// Squared Euclidean distance. Four independent accumulators let the compiler vectorise the
/// loop while keeping the summation order fixed.
#[inline]
pub fn sq_dist(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let ca = a.chunks_exact(4);
    let cb = b.chunks_exact(4);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for i in 0..4 {
            let d = x[i] - y[i];
            acc[i] += d * d;
        }
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (x, y) in ra.iter().zip(rb) {
        let d = x - y;
        s += d * d;
    }
    s
}

/// Mean per-joint Euclidean distance of two flattened poses (x y z per joint), in the poses'
/// units. This is the quantity the benchmark scores, so the motion graph uses it for its
/// transition costs too.
#[inline]
pub fn mean_joint_dist(a: &[f64], b: &[f64]) -> f64 {
    let joints = a.len() / 3;
    if joints == 0 {
        return 0.0;
    }
    let mut s = 0.0;
    for (x, y) in a.chunks_exact(3).zip(b.chunks_exact(3)) {
        let (d0, d1, d2) = (x[0] - y[0], x[1] - y[1], x[2] - y[2]);
        s += (d0 * d0 + d1 * d1 + d2 * d2).sqrt();
    }
    s / joints as f64
}

/// Keeps the `k` smallest `(distance, index)` pairs, ties broken by the smaller index, so the
/// selection does not depend on the order candidates arrive in.
#[derive(Debug, Clone)]
pub struct TopK {
    k: usize,
    items: Vec<(f64, u32)>,
}

impl TopK {
    pub fn new(k: usize) -> Self {
        TopK {
            k,
            items: Vec::with_capacity(k + 1),
        }
    }
    #[inline]
    fn less(a: (f64, u32), b: (f64, u32)) -> bool {
        a.0 < b.0 || (a.0 == b.0 && a.1 < b.1)
    }
    /// The current admission threshold (infinite until `k` items are held).
    #[inline]
    pub fn worst(&self) -> f64 {
        if self.items.len() < self.k {
            f64::INFINITY
        } else {
            self.items.last().map(|x| x.0).unwrap_or(f64::INFINITY)
        }
    }
    #[inline]
    pub fn push(&mut self, d: f64, idx: u32) {
        if self.k == 0 || d.is_nan() || d > self.worst() {
            return;
        }
        let item = (d, idx);
        if self.items.len() == self.k {
            match self.items.last() {
                Some(&last) if Self::less(item, last) => {
                    self.items.pop();
                }
                _ => return,
            }
        }
        let pos = self
            .items
            .iter()
            .position(|&x| Self::less(item, x))
            .unwrap_or(self.items.len());
        self.items.insert(pos, item);
    }
    /// Sorted ascending.
    pub fn into_sorted(self) -> Vec<(f64, u32)> {
        self.items
    }
}

/// Principal axes of row-major data (`rows x dim`), largest variance first.
pub struct Pca {
    pub mean: Vec<f64>,
    /// `out_dim x dim`, row-major: each row one unit axis.
    pub axes: Vec<f64>,
    pub out_dim: usize,
    /// Fraction of the total variance the kept axes explain.
    pub explained: f64,
}

impl Pca {
    /// `None` when the eigen-solver does not converge (never seen on finite data; the caller
    /// turns it into an error rather than panicking).
    pub fn fit(data: &[f64], dim: usize, out_dim: usize) -> Option<Pca> {
        let rows = data.len().checked_div(dim)?;
        if rows == 0 {
            return None;
        }
        let mut mean = vec![0.0; dim];
        for r in data.chunks_exact(dim) {
            for (m, v) in mean.iter_mut().zip(r) {
                *m += v;
            }
        }
        for m in &mut mean {
            *m /= rows as f64;
        }
        // Covariance, upper triangle, accumulated row by row in a fixed order.
        let mut cov = vec![0.0; dim * dim];
        let mut centred = vec![0.0; dim];
        for r in data.chunks_exact(dim) {
            for (c, (v, m)) in centred.iter_mut().zip(r.iter().zip(&mean)) {
                *c = v - m;
            }
            for i in 0..dim {
                let ci = centred[i];
                if ci == 0.0 {
                    continue;
                }
                let row = &mut cov[i * dim..(i + 1) * dim];
                for j in i..dim {
                    row[j] += ci * centred[j];
                }
            }
        }
        for i in 0..dim {
            for j in i..dim {
                let v = cov[i * dim + j] / rows as f64;
                cov[i * dim + j] = v;
                cov[j * dim + i] = v;
            }
        }
        let m = nalgebra::DMatrix::from_row_slice(dim, dim, &cov);
        let eig = nalgebra::SymmetricEigen::try_new(m, 1e-13, 100_000)?;
        let mut order: Vec<usize> = (0..dim).collect();
        order.sort_by(|&a, &b| {
            eig.eigenvalues[b]
                .total_cmp(&eig.eigenvalues[a])
                .then(a.cmp(&b))
        });
        let out_dim = out_dim.min(dim);
        let total: f64 = eig.eigenvalues.iter().map(|v| v.max(0.0)).sum();
        let kept: f64 = order[..out_dim]
            .iter()
            .map(|&i| eig.eigenvalues[i].max(0.0))
            .sum();
        let mut axes = Vec::with_capacity(out_dim * dim);
        for &i in &order[..out_dim] {
            let col = eig.eigenvectors.column(i);
            // Fix the sign (largest-magnitude component positive) so the projection is a
            // function of the data alone.
            let mut big = 0usize;
            for d in 0..dim {
                if col[d].abs() > col[big].abs() {
                    big = d;
                }
            }
            let s = if col[big] < 0.0 { -1.0 } else { 1.0 };
            axes.extend(col.iter().map(|v| v * s));
        }
        Some(Pca {
            mean,
            axes,
            out_dim,
            explained: if total > 0.0 { kept / total } else { 1.0 },
        })
    }

    pub fn project_into(mean: &[f64], axes: &[f64], out_dim: usize, x: &[f64], out: &mut [f64]) {
        let dim = mean.len();
        for (k, o) in out.iter_mut().enumerate().take(out_dim) {
            let axis = &axes[k * dim..(k + 1) * dim];
            let mut s = 0.0;
            for d in 0..dim {
                s += axis[d] * (x[d] - mean[d]);
            }
            *o = s;
        }
    }
}

/// Logistic regression `p = sigmoid(w . x + b)` on standardised inputs, fitted by full-batch
/// gradient descent with L2 regularisation and balanced class weights (sitting is often the
/// minority class). Deterministic: no sampling, fixed summation order.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Logistic {
    pub mean: Vec<f64>,
    /// 0 for inputs that were constant in training: they carry no information.
    pub inv_scale: Vec<f64>,
    pub weights: Vec<f64>,
    pub bias: f64,
}

pub fn sigmoid(z: f64) -> f64 {
    if z >= 0.0 {
        1.0 / (1.0 + (-z).exp())
    } else {
        let e = z.exp();
        e / (1.0 + e)
    }
}

impl Logistic {
    /// `x` is `rows x dim`; `y` one label per row; both classes must be present.
    pub fn fit(x: &[f64], dim: usize, y: &[bool], iters: usize, l2: f64) -> Logistic {
        let rows = y.len();
        let (mean, inv_scale) = standardiser(x, dim);
        let z: Vec<f64> = x
            .chunks_exact(dim)
            .flat_map(|r| {
                r.iter()
                    .zip(&mean)
                    .zip(&inv_scale)
                    .map(|((v, m), s)| ((v - m) * s).clamp(-8.0, 8.0))
            })
            .collect();
        let pos = y.iter().filter(|v| **v).count().max(1) as f64;
        let neg = (rows as f64 - pos).max(1.0);
        let (wp, wn) = (0.5 / pos, 0.5 / neg);
        let mut w = vec![0.0; dim];
        let mut b = 0.0;
        let mut grad = vec![0.0; dim];
        // Inputs are standardised and clamped, so a fixed step is stable.
        let lr = 1.0;
        for _ in 0..iters {
            grad.iter_mut().for_each(|g| *g = 0.0);
            let mut gb = 0.0;
            for (r, &label) in z.chunks_exact(dim).zip(y) {
                let mut s = b;
                for d in 0..dim {
                    s += w[d] * r[d];
                }
                let p = sigmoid(s);
                let (t, cw) = if label { (1.0, wp) } else { (0.0, wn) };
                let e = (p - t) * cw;
                gb += e;
                for d in 0..dim {
                    grad[d] += e * r[d];
                }
            }
            for d in 0..dim {
                w[d] -= lr * (grad[d] + l2 * w[d]);
            }
            b -= lr * gb;
        }
        Logistic {
            mean,
            inv_scale,
            weights: w,
            bias: b,
        }
    }

    pub fn logit(&self, x: &[f64]) -> f64 {
        let mut s = self.bias;
        for (((&v, &w), &m), &inv) in x
            .iter()
            .zip(&self.weights)
            .zip(&self.mean)
            .zip(&self.inv_scale)
        {
            // A missing value counts as the training mean.
            let z = if v.is_finite() {
                ((v - m) * inv).clamp(-8.0, 8.0)
            } else {
                0.0
            };
            s += w * z;
        }
        s
    }
}

/// Per-dimension mean and inverse standard deviation (0 for constant dimensions).
pub fn standardiser(x: &[f64], dim: usize) -> (Vec<f64>, Vec<f64>) {
    let rows = x.len().checked_div(dim).unwrap_or(0);
    let mut mean = vec![0.0; dim];
    let mut var = vec![0.0; dim];
    if rows == 0 {
        return (mean, vec![0.0; dim]);
    }
    for r in x.chunks_exact(dim) {
        for (m, v) in mean.iter_mut().zip(r) {
            *m += v;
        }
    }
    mean.iter_mut().for_each(|m| *m /= rows as f64);
    for r in x.chunks_exact(dim) {
        for d in 0..dim {
            let c = r[d] - mean[d];
            var[d] += c * c;
        }
    }
    let inv = var
        .iter()
        .map(|v| {
            let sd = (v / rows as f64).sqrt();
            if sd > 1e-9 {
                1.0 / sd
            } else {
                0.0
            }
        })
        .collect();
    (mean, inv)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topk_keeps_smallest_with_index_ties() {
        let mut t = TopK::new(3);
        for (d, i) in [
            (5.0, 0),
            (1.0, 1),
            (3.0, 2),
            (1.0, 0),
            (2.0, 9),
            (f64::NAN, 4),
            (0.5, 7),
        ] {
            t.push(d, i);
        }
        assert_eq!(t.into_sorted(), vec![(0.5, 7), (1.0, 0), (1.0, 1)]);
    }

    #[test]
    fn pca_finds_the_dominant_axis() {
        let mut data = Vec::new();
        for i in 0..200 {
            let t = i as f64 / 10.0 - 10.0;
            let n = ((i * 7919) % 13) as f64 / 130.0;
            data.extend([t, 2.0 * t + n, n]);
        }
        let p = Pca::fit(&data, 3, 1).unwrap();
        let a = &p.axes[..3];
        assert!((a[1] / a[0] - 2.0).abs() < 0.05, "{a:?}");
        assert!(p.explained > 0.99);
    }

    #[test]
    fn logistic_separates_a_threshold() {
        let x: Vec<f64> = (0..400).map(|i| i as f64 / 40.0).collect();
        let y: Vec<bool> = x.iter().map(|v| *v > 7.0).collect();
        let m = Logistic::fit(&x, 1, &y, 300, 1e-4);
        assert!(sigmoid(m.logit(&[9.0])) > 0.8);
        assert!(sigmoid(m.logit(&[2.0])) < 0.2);
    }
}
