//! The assignment step of Lloyd's iterations, exact and fast.
//!
//! * Screening by matrix products: for a block of rows, |c|^2 - 2 x.c against every centroid
//!   is one gemm. That form loses digits to cancellation, so every centroid within a bound of
//!   the rounding error of the smallest is measured again exactly with [`sq_dist`]: the exact
//!   nearest centroid is always among them, so the answer is the exact one (the lowest index
//!   among the nearest, as a plain scan gives).
//! * Bounds (Hamerly 2010): each row keeps an upper bound on the distance to its centroid and
//!   a lower bound on the distance to any other. When the centroids move, the bounds move by
//!   at most the moves; a row whose upper bound stays below its lower bound (or below half the
//!   distance from its centroid to the nearest other) cannot change centroid and is skipped.
//!   Only the other rows are screened. A safety margin far above the rounding error keeps a
//!   near-tie from being skipped, so the result is still the exact scan's.
//!
//! Blocks of rows are fixed ([`BLOCK_ROWS`]), not taken from the thread count, and every
//! row's answer is exact, so no thread count changes a bit.

use crate::linalg::sq_dist;
use rayon::prelude::*;

/// Rows per gemm block: its products (rows x k) stay in the core's cache.
const BLOCK_ROWS: usize = 64;

/// Relative margin of the bound tests, far above the rounding of the bounds' updates.
const MARGIN: f64 = 1e-9;

#[inline]
pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// A row's nearest centroid: its index, the exact squared distance, and a lower bound on the
/// distance (not squared) to every other centroid.
#[derive(Debug, Clone, Copy)]
pub(super) struct Nearest {
    pub label: usize,
    pub d2: f64,
    pub second: f64,
}

/// The centroids' squared norms.
pub(super) fn norms_of(centroids: &[f64], dim: usize) -> Vec<f64> {
    centroids.chunks_exact(dim).map(|c| dot(c, c)).collect()
}

/// Each row's `|c|^2 - 2 x.c` against every centroid, written into `out` (rows x k).
fn products(
    block: &[f64],
    rows: usize,
    dim: usize,
    centroids: &[f64],
    c_norms: &[f64],
    out: &mut Vec<f64>,
) {
    let k = c_norms.len();
    out.clear();
    for _ in 0..rows {
        out.extend_from_slice(c_norms);
    }
    // SAFETY: `out` is rows x k (row-major), `block` rows x dim (row-major), the right
    // operand the dim x k transpose of `centroids` (k x dim, row-major); every index lies
    // within the slices, and `out` aliases neither input.
    unsafe {
        gemm::gemm(
            rows,
            k,
            dim,
            out.as_mut_ptr(),
            1,
            k as isize,
            true,
            block.as_ptr(),
            1,
            dim as isize,
            centroids.as_ptr(),
            dim as isize,
            1,
            1.0,
            -2.0,
            false,
            false,
            false,
            // one thread per block: the blocks run in parallel instead
            gemm::Parallelism::None,
        );
    }
}

/// The exact nearest centroid of each of `rows` (indices into `data`).
pub(super) fn assign_rows(
    data: &[f64],
    dim: usize,
    norms: &[f64],
    centroids: &[f64],
    rows: &[usize],
) -> Vec<Nearest> {
    let k = centroids.len() / dim;
    let c_norms = norms_of(centroids, dim);
    let c_max = c_norms.iter().copied().fold(0.0, f64::max);
    // Each of |x|^2, |c|^2 and x.c is off by at most about dim * eps times |x|^2 + |c|^2
    // (2|x||c| <= |x|^2 + |c|^2), two screened distances by twice that; 4 is margin.
    let slack = 8.0 * (dim as f64 + 4.0) * f64::EPSILON;
    let chunks: Vec<&[usize]> = rows.chunks(BLOCK_ROWS).collect();
    let per_chunk: Vec<Vec<Nearest>> = chunks
        .into_par_iter()
        .map(|chunk| {
            let block: Vec<f64> = chunk
                .iter()
                .flat_map(|&i| data[i * dim..(i + 1) * dim].iter().copied())
                .collect();
            let mut screened_all = Vec::new();
            products(
                &block,
                chunk.len(),
                dim,
                centroids,
                &c_norms,
                &mut screened_all,
            );
            chunk
                .iter()
                .enumerate()
                .map(|(r, &i)| {
                    // the screened distance less |x|^2, which is the same for every centroid
                    let screened = &screened_all[r * k..(r + 1) * k];
                    let lowest = screened.iter().copied().fold(f64::INFINITY, f64::min);
                    let err = slack * (norms[i] + c_max);
                    let x = &data[i * dim..(i + 1) * dim];
                    let mut best = (0usize, f64::INFINITY);
                    for (c, &v) in screened.iter().enumerate() {
                        if v <= lowest + err {
                            let d = sq_dist(x, &centroids[c * dim..(c + 1) * dim]);
                            if d < best.1 {
                                best = (c, d);
                            }
                        }
                    }
                    let other = screened
                        .iter()
                        .enumerate()
                        .filter(|(c, _)| *c != best.0)
                        .map(|(_, &v)| v)
                        .fold(f64::INFINITY, f64::min);
                    let second = (other + norms[i] - err).max(0.0).sqrt();
                    Nearest {
                        label: best.0,
                        d2: best.1,
                        second,
                    }
                })
                .collect()
        })
        .collect();
    per_chunk.into_iter().flatten().collect()
}

/// For each centroid, a lower bound on half its distance to the nearest other centroid.
fn half_separation(centroids: &[f64], dim: usize) -> Vec<f64> {
    let k = centroids.len() / dim;
    if k < 2 {
        return vec![f64::INFINITY; k];
    }
    let c_norms = norms_of(centroids, dim);
    let c_max = c_norms.iter().copied().fold(0.0, f64::max);
    let err = 8.0 * (dim as f64 + 4.0) * f64::EPSILON * 2.0 * c_max;
    let mut out = Vec::new();
    products(centroids, k, dim, centroids, &c_norms, &mut out);
    (0..k)
        .map(|j| {
            let nearest = (0..k)
                .filter(|&o| o != j)
                .map(|o| out[j * k + o])
                .fold(f64::INFINITY, f64::min);
            0.5 * (nearest + c_norms[j] - err).max(0.0).sqrt()
        })
        .collect()
}

/// The assignment of every row, kept from iteration to iteration with its bounds.
pub(super) struct Assignment {
    pub label: Vec<usize>,
    upper: Vec<f64>,
    lower: Vec<f64>,
    norms: Vec<f64>,
}

impl Assignment {
    /// Every row assigned from scratch.
    pub fn new(data: &[f64], dim: usize, centroids: &[f64]) -> Assignment {
        let n = data.len() / dim;
        let norms: Vec<f64> = data.chunks_exact(dim).map(|x| dot(x, x)).collect();
        let all: Vec<usize> = (0..n).collect();
        let near = assign_rows(data, dim, &norms, centroids, &all);
        Assignment {
            label: near.iter().map(|a| a.label).collect(),
            upper: near.iter().map(|a| a.d2.sqrt()).collect(),
            lower: near.iter().map(|a| a.second).collect(),
            norms,
        }
    }

    /// Reassign after the centroids moved from `old` to `new`; `true` when no label changed.
    pub fn update(&mut self, data: &[f64], dim: usize, old: &[f64], new: &[f64]) -> bool {
        let moves: Vec<f64> = old
            .chunks_exact(dim)
            .zip(new.chunks_exact(dim))
            .map(|(a, b)| sq_dist(a, b).sqrt())
            .collect();
        let (mut first, mut second, mut arg) = (0.0f64, 0.0f64, usize::MAX);
        for (j, &m) in moves.iter().enumerate() {
            if m > first {
                second = first;
                first = m;
                arg = j;
            } else if m > second {
                second = m;
            }
        }
        let half = half_separation(new, dim);
        let label = &self.label;
        let stale: Vec<usize> = self
            .upper
            .par_iter_mut()
            .zip(self.lower.par_iter_mut())
            .enumerate()
            .filter_map(|(i, (u, l))| {
                let a = label[i];
                *u += moves[a];
                *l -= if a == arg { second } else { first };
                let limit = l.max(half[a]) * (1.0 - MARGIN);
                if *u < limit {
                    return None;
                }
                *u = sq_dist(&data[i * dim..(i + 1) * dim], &new[a * dim..(a + 1) * dim]).sqrt();
                if *u < limit {
                    None
                } else {
                    Some(i)
                }
            })
            .collect();
        let near = assign_rows(data, dim, &self.norms, new, &stale);
        let mut same = true;
        for (&i, a) in stale.iter().zip(near) {
            same &= self.label[i] == a.label;
            self.label[i] = a.label;
            self.upper[i] = a.d2.sqrt();
            self.lower[i] = a.second;
        }
        same
    }

    /// The exact squared distance of every row to its centroid in `centroids`.
    pub fn distances(&self, data: &[f64], dim: usize, centroids: &[f64]) -> Vec<f64> {
        self.label
            .par_iter()
            .enumerate()
            .map(|(i, &a)| {
                sq_dist(
                    &data[i * dim..(i + 1) * dim],
                    &centroids[a * dim..(a + 1) * dim],
                )
            })
            .collect()
    }
}
