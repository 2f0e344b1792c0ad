//! K-means (Lloyd's iterations) with k-means++ seeding, used to quantise poses into clusters
//! by MotionGraph here and by the You2Me model crate.
//!
//! Deterministic for a seed on any thread count: the seeding draws from one ChaCha8 stream,
//! the assignment step runs fixed blocks of rows in parallel and gives each row the exact
//! nearest centroid (screened by one matrix product per block, then confirmed exactly), and
//! every sum is taken in a fixed order (centroid means run per cluster over its members in
//! index order), so no reduction tree can change a bit.

mod assign;

use crate::error::MethodError;
use crate::linalg::sq_dist;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KMeans {
    pub dim: usize,
    /// At most `k` centroids: fewer when the data has fewer distinct points than `k`.
    pub centroids: Vec<Vec<f64>>,
    /// Nearest centroid of every input row (consistent with the final centroids).
    pub assignment: Vec<usize>,
    /// Sum of squared distances of the rows to their centroids.
    pub inertia: f64,
    /// Lloyd iterations run.
    pub iterations: usize,
    /// Whether the assignment stopped changing before the iteration cap.
    pub converged: bool,
}

impl KMeans {
    pub fn k(&self) -> usize {
        self.centroids.len()
    }
    /// Index of the nearest centroid (the lowest index on ties); 0 for an empty model.
    pub fn nearest(&self, x: &[f64]) -> usize {
        let mut best = (f64::INFINITY, 0usize);
        for (i, c) in self.centroids.iter().enumerate() {
            let d = sq_dist(c, x);
            if d < best.0 {
                best = (d, i);
            }
        }
        best.1
    }
    /// Number of rows assigned to each centroid.
    pub fn sizes(&self) -> Vec<usize> {
        let mut s = vec![0; self.k()];
        for &a in &self.assignment {
            if let Some(v) = s.get_mut(a) {
                *v += 1;
            }
        }
        s
    }
}

/// Cluster `data` (one row per point, all of the same length) into at most `k` clusters.
/// `iters` caps Lloyd's iterations (0 keeps the k-means++ seeds).
pub fn kmeans(data: &[Vec<f64>], k: usize, iters: usize, seed: u64) -> Result<KMeans, MethodError> {
    let dim = data.first().map(|r| r.len()).unwrap_or(0);
    if let Some((i, r)) = data.iter().enumerate().find(|(_, r)| r.len() != dim) {
        return Err(MethodError::KMeans(format!(
            "row {i} has {} values, row 0 has {dim}",
            r.len()
        )));
    }
    let flat: Vec<f64> = data.iter().flat_map(|r| r.iter().copied()).collect();
    kmeans_flat(&flat, dim, k, iters, seed)
}

/// [`kmeans`] on a row-major matrix of `data.len() / dim` rows.
pub fn kmeans_flat(
    data: &[f64],
    dim: usize,
    k: usize,
    iters: usize,
    seed: u64,
) -> Result<KMeans, MethodError> {
    check_input(data, dim, k)?;
    let centroids = kmeans_pp(data, dim, k, seed);
    Ok(lloyd(data, dim, centroids, iters))
}

/// What [`kmeans_pp`] and [`lloyd`] need of their input: rows of `dim >= 1` finite values,
/// at least one, and `k >= 1`.
pub fn check_input(data: &[f64], dim: usize, k: usize) -> Result<(), MethodError> {
    if dim == 0 {
        return Err(MethodError::KMeans("rows have no values".into()));
    }
    if data.is_empty() {
        return Err(MethodError::KMeans("no rows to cluster".into()));
    }
    if !data.len().is_multiple_of(dim) {
        return Err(MethodError::KMeans(format!(
            "{} values are not a whole number of rows of {dim}",
            data.len()
        )));
    }
    if k == 0 {
        return Err(MethodError::KMeans("k must be at least 1".into()));
    }
    if let Some(i) = data.iter().position(|v| !v.is_finite()) {
        return Err(MethodError::KMeans(format!(
            "row {} has a non-finite value",
            i / dim
        )));
    }
    Ok(())
}

/// k-means++ seeding of `data` (as [`check_input`] accepts): at most `k` rows, each next one
/// drawn with probability proportional to its squared distance to the nearest seed so far;
/// fewer when the data has fewer distinct rows. Row-major, `dim` values each.
pub fn kmeans_pp(data: &[f64], dim: usize, k: usize, seed: u64) -> Vec<f64> {
    let n = data.len() / dim;
    let row = |i: usize| &data[i * dim..(i + 1) * dim];
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let first = rng.random_range(0..n);
    let mut seeds = vec![first];
    let mut d2: Vec<f64> = (0..n)
        .into_par_iter()
        .map(|i| sq_dist(row(i), row(first)))
        .collect();
    while seeds.len() < k.min(n) {
        let total: f64 = d2.iter().sum();
        if total.is_nan() || total <= 0.0 {
            // Every point coincides with a seed: there are no more distinct points.
            break;
        }
        let u = rng.random::<f64>() * total;
        let mut acc = 0.0;
        let mut pick = None;
        for (i, &w) in d2.iter().enumerate() {
            if w > 0.0 {
                acc += w;
                pick = Some(i);
                if acc > u {
                    break;
                }
            }
        }
        let Some(next) = pick else { break };
        seeds.push(next);
        let c = row(next);
        d2.par_iter_mut().enumerate().for_each(|(i, v)| {
            let d = sq_dist(row(i), c);
            if d < *v {
                *v = d;
            }
        });
    }
    seeds.iter().flat_map(|&s| row(s).iter().copied()).collect()
}

/// Lloyd's iterations from `centroids` (row-major, `dim` values each, at least one), at most
/// `iters` of them, on data [`check_input`] accepts.
pub fn lloyd(data: &[f64], dim: usize, mut centroids: Vec<f64>, iters: usize) -> KMeans {
    let n = data.len() / dim;
    let row = |i: usize| &data[i * dim..(i + 1) * dim];
    let kk = centroids.len() / dim;

    let mut assign = assign::Assignment::new(data, dim, &centroids);
    let mut iterations = 0;
    let mut converged = false;
    for _ in 0..iters {
        // Update step: per-cluster means over members in index order.
        let mut members: Vec<Vec<u32>> = vec![Vec::new(); kk];
        for (i, &c) in assign.label.iter().enumerate() {
            members[c].push(i as u32);
        }
        let means: Vec<Option<Vec<f64>>> = members
            .par_iter()
            .map(|m| {
                if m.is_empty() {
                    return None;
                }
                let mut s = vec![0.0; dim];
                for &i in m {
                    for (a, v) in s.iter_mut().zip(row(i as usize)) {
                        *a += v;
                    }
                }
                let inv = 1.0 / m.len() as f64;
                s.iter_mut().for_each(|a| *a *= inv);
                Some(s)
            })
            .collect();
        // Empty clusters move to the points worst served by their centroids, so no centroid is
        // wasted (deterministic order: largest distance first, then lowest index).
        let empties = means.iter().filter(|m| m.is_none()).count();
        let mut far: Vec<usize> = Vec::new();
        if empties > 0 {
            let d2 = assign.distances(data, dim, &centroids);
            let mut order: Vec<usize> = (0..n).collect();
            order.sort_by(|&a, &b| d2[b].total_cmp(&d2[a]).then(a.cmp(&b)));
            far = order.into_iter().take(empties).collect();
        }
        let old = centroids.clone();
        let mut far_iter = far.into_iter();
        for (c, m) in means.into_iter().enumerate() {
            let target = &mut centroids[c * dim..(c + 1) * dim];
            match m {
                Some(mean) => target.copy_from_slice(&mean),
                None => {
                    if let Some(p) = far_iter.next() {
                        target.copy_from_slice(row(p));
                    }
                }
            }
        }
        let same = assign.update(data, dim, &old, &centroids);
        iterations += 1;
        if same {
            converged = true;
            break;
        }
    }
    let inertia = assign.distances(data, dim, &centroids).iter().sum();
    KMeans {
        dim,
        centroids: centroids.chunks_exact(dim).map(|c| c.to_vec()).collect(),
        assignment: assign.label,
        inertia,
        iterations,
        converged,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blobs(seed: u64) -> Vec<Vec<f64>> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let centres = [[0.0, 0.0], [10.0, 0.0], [0.0, 10.0], [10.0, 10.0]];
        (0..400)
            .map(|i| {
                let c = centres[i % 4];
                vec![
                    c[0] + rng.random::<f64>() - 0.5,
                    c[1] + rng.random::<f64>() - 0.5,
                ]
            })
            .collect()
    }

    #[test]
    fn recovers_separated_blobs_and_is_deterministic() {
        let data = blobs(3);
        let a = kmeans(&data, 4, 50, 11).unwrap();
        let b = kmeans(&data, 4, 50, 11).unwrap();
        assert_eq!(a, b, "same seed, same result");
        assert!(a.converged);
        assert_eq!(a.k(), 4);
        // every blob is one cluster
        for i in 0..data.len() {
            assert_eq!(a.assignment[i], a.assignment[i % 4], "point {i}");
        }
        let mut s = a.sizes();
        s.sort();
        assert_eq!(s, vec![100; 4]);
        assert!(a.inertia < 400.0 * 0.5);
        assert_eq!(a.nearest(&[9.8, 0.1]), a.assignment[1]);
    }

    #[test]
    fn more_clusters_than_distinct_points() {
        let data = vec![vec![1.0, 1.0], vec![1.0, 1.0], vec![2.0, 2.0]];
        let m = kmeans(&data, 10, 10, 0).unwrap();
        assert_eq!(m.k(), 2);
        assert_eq!(m.inertia, 0.0);
        assert_eq!(m.assignment[0], m.assignment[1]);
        assert_ne!(m.assignment[0], m.assignment[2]);
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        assert!(kmeans(&[], 3, 10, 0).is_err());
        assert!(kmeans(&[vec![1.0], vec![1.0, 2.0]], 1, 10, 0).is_err());
        assert!(kmeans(&[vec![f64::NAN]], 1, 10, 0).is_err());
        assert!(kmeans(&[vec![1.0]], 0, 10, 0).is_err());
        assert!(kmeans_flat(&[1.0, 2.0, 3.0], 2, 1, 10, 0).is_err());
        assert!(kmeans(&[vec![]], 1, 10, 0).is_err());
    }

    /// The exact scan the screened assignment must reproduce.
    fn assign_by_scan(data: &[f64], dim: usize, centroids: &[f64]) -> Vec<(usize, f64)> {
        data.chunks_exact(dim)
            .map(|x| {
                let mut best = (0usize, f64::INFINITY);
                for (c, cent) in centroids.chunks_exact(dim).enumerate() {
                    let d = sq_dist(x, cent);
                    if d < best.1 {
                        best = (c, d);
                    }
                }
                best
            })
            .collect()
    }

    #[test]
    fn screened_assignment_is_the_exact_scan_even_at_near_ties() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for (n, dim, k, offset) in [
            (1000usize, 48usize, 70usize, 0.0),
            (700, 75, 33, 0.5),
            (300, 3, 300, 1e3),
        ] {
            // pose-like rows far from the origin (cancellation), and centroids that are
            // copies of rows nudged by less than the screening error (near-ties), some exact
            // duplicates (ties: the lowest index wins)
            let data: Vec<f64> = (0..n * dim)
                .map(|_| offset + rng.random::<f64>() * 0.1)
                .collect();
            let mut centroids: Vec<f64> = Vec::with_capacity(k * dim);
            for c in 0..k {
                let src = (c * 7) % n;
                centroids.extend(
                    data[src * dim..(src + 1) * dim]
                        .iter()
                        .map(|v| v + if c % 3 == 0 { 0.0 } else { 1e-13 * c as f64 }),
                );
            }
            let dup = centroids[..dim].to_vec();
            centroids[dim..2 * dim].copy_from_slice(&dup);
            let norms: Vec<f64> = data.chunks_exact(dim).map(|x| assign::dot(x, x)).collect();
            let rows: Vec<usize> = (0..n).collect();
            let fast = assign::assign_rows(&data, dim, &norms, &centroids, &rows);
            let scan = assign_by_scan(&data, dim, &centroids);
            for (i, (a, b)) in fast.iter().zip(&scan).enumerate() {
                assert_eq!(a.label, b.0, "row {i} ({n} x {dim}, k {k})");
                assert_eq!(a.d2.to_bits(), b.1.to_bits(), "row {i}");
                let others = centroids
                    .chunks_exact(dim)
                    .enumerate()
                    .filter(|(c, _)| *c != a.label);
                let nearest_other = others
                    .map(|(_, c)| sq_dist(&data[i * dim..(i + 1) * dim], c).sqrt())
                    .fold(f64::INFINITY, f64::min);
                assert!(
                    a.second <= nearest_other,
                    "row {i}: {} is no lower bound of {nearest_other}",
                    a.second
                );
            }
        }
    }

    /// Lloyd's iterations with an exact scan for every row in every iteration: what the
    /// screened, bounded assignment must reproduce bit for bit.
    fn lloyd_by_scan(data: &[f64], dim: usize, mut centroids: Vec<f64>, iters: usize) -> KMeans {
        let n = data.len() / dim;
        let kk = centroids.len() / dim;
        let mut assign = assign_by_scan(data, dim, &centroids);
        let (mut iterations, mut converged) = (0, false);
        for _ in 0..iters {
            let mut members: Vec<Vec<usize>> = vec![Vec::new(); kk];
            for (i, &(c, _)) in assign.iter().enumerate() {
                members[c].push(i);
            }
            let mut order: Vec<usize> = (0..n).collect();
            order.sort_by(|&a, &b| assign[b].1.total_cmp(&assign[a].1).then(a.cmp(&b)));
            let mut far = order.into_iter();
            for (c, m) in members.iter().enumerate() {
                let target = &mut centroids[c * dim..(c + 1) * dim];
                if m.is_empty() {
                    if let Some(p) = far.next() {
                        target.copy_from_slice(&data[p * dim..(p + 1) * dim]);
                    }
                    continue;
                }
                let mut s = vec![0.0; dim];
                for &i in m {
                    for (a, v) in s.iter_mut().zip(&data[i * dim..(i + 1) * dim]) {
                        *a += v;
                    }
                }
                let inv = 1.0 / m.len() as f64;
                for (t, v) in target.iter_mut().zip(&s) {
                    *t = v * inv;
                }
            }
            let next = assign_by_scan(data, dim, &centroids);
            iterations += 1;
            let same = next.iter().zip(&assign).all(|(a, b)| a.0 == b.0);
            assign = next;
            if same {
                converged = true;
                break;
            }
        }
        KMeans {
            dim,
            centroids: centroids.chunks_exact(dim).map(|c| c.to_vec()).collect(),
            inertia: assign.iter().map(|a| a.1).sum(),
            assignment: assign.into_iter().map(|a| a.0).collect(),
            iterations,
            converged,
        }
    }

    #[test]
    fn bounded_lloyd_is_the_plain_scan_bit_for_bit() {
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        for (n, dim, k, offset) in [
            (2000usize, 48usize, 60usize, 0.0),
            (1500, 75, 120, 0.5),
            (400, 2, 30, 100.0),
        ] {
            // clustered rows (pose-like: structure plus noise), far from the origin in one case
            let centres: Vec<f64> = (0..20 * dim)
                .map(|_| offset + rng.random::<f64>())
                .collect();
            let data: Vec<f64> = (0..n)
                .flat_map(|i| {
                    let c = (i * 7) % 20;
                    centres[c * dim..(c + 1) * dim]
                        .iter()
                        .map(|v| v + 0.05 * rng.random::<f64>())
                        .collect::<Vec<_>>()
                })
                .collect();
            let seeds = kmeans_pp(&data, dim, k, 3);
            let fast = lloyd(&data, dim, seeds.clone(), 100);
            let slow = lloyd_by_scan(&data, dim, seeds, 100);
            assert!(
                fast.iterations > 1,
                "{n} x {dim}: the bounds must be exercised"
            );
            assert_eq!(fast.assignment, slow.assignment, "{n} x {dim}, k {k}");
            assert_eq!(fast.iterations, slow.iterations);
            let bits = |m: &KMeans| -> Vec<u64> {
                m.centroids
                    .iter()
                    .flatten()
                    .map(|v| v.to_bits())
                    .chain([m.inertia.to_bits()])
                    .collect()
            };
            assert_eq!(bits(&fast), bits(&slow), "{n} x {dim}, k {k}");
        }
    }

    #[test]
    fn the_result_does_not_depend_on_the_thread_count() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let data: Vec<f64> = (0..3000 * 12).map(|_| rng.random::<f64>()).collect();
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| kmeans_flat(&data, 12, 40, 30, 5).unwrap())
        };
        let one = run(1);
        for threads in [2, 3, 7] {
            assert_eq!(run(threads), one, "{threads} threads");
        }
    }

    #[test]
    fn different_seeds_can_differ_but_each_is_reproducible() {
        let data = blobs(5);
        for seed in 0..4 {
            assert_eq!(
                kmeans(&data, 7, 20, seed).unwrap(),
                kmeans(&data, 7, 20, seed).unwrap()
            );
        }
    }
}
