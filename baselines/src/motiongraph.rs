//! `motiongraph` and `motiongraph2`: a reconstruction of Jiang & Grauman, "Seeing Invisible
//! Poses" (CVPR 2017), as described in `reference/methods.md`. The full paper is not at hand,
//! so every choice below is this project's and is written into the model card.
//!
//! * **Quantisation.** Person-centric training poses are clustered with k-means (K = 500 over
//!   the whole body; `motiongraph2`: K_upp = 700 over the upper joints and K_bot = 100 over
//!   the lower joints, each node carrying both labels).
//! * **Per-frame classifier.** Each frame's 135 homography numbers m_t are standardised
//!   (training mean and deviation, clamped to +-10 so a degenerate homography cannot dominate),
//!   joined with their mean over a window of +-`window` frames (the motion over about a second,
//!   which is what a posture change looks like), and projected onto the top `pca_dims`
//!   principal axes of the training frames. A k-nearest-neighbour vote over the training
//!   frames in that space (Gaussian weights, bandwidth = the k-th neighbour's distance) gives
//!   p_t(c) = (1 - eps) vote(c) + eps / K over the clusters.
//! * **Sit/stand cue.** p_t(sit) from a logistic regression on the scene feature s_t when the
//!   model was trained with one and the sequence has it (logits averaged over +-`scene_smooth`
//!   frames), otherwise from a logistic regression on long-window statistics of the projected
//!   motion features (mean and mean square over +-`sit_window` frames: how much and how the
//!   camera moves). Labels come from the posture rule of [`crate::posture`].
//! * **Implicit motion graph.** Nodes are the training frames. From node f the path may follow
//!   its training sequence to f + 1 for free, or jump to one of the `jump_k` poses nearest to
//!   pose(f + 1) (pose(f) at a sequence's end) for alpha + beta * d, d = mean joint distance in
//!   shoulder widths. The feature neighbours of frame t are also reachable, from the best
//!   `feature_jump_sources` paths, at the same jump cost: a jump the pose graph alone could only
//!   make in many steps.
//! * **Decoding.** Beam-limited Viterbi minimising the sum over frames of
//!   `-log p_t(cluster(node))` (upper plus lower for `motiongraph2`)
//!   plus `sit_weight * -log p_t(sit state of node)` plus `lambda * transition cost`; the
//!   output is the chosen training frame's pose.
//!
//! Decoding streams (`decode.rs`): memory holds the features' look-ahead and the stretch of
//! frames on which the beam's paths still disagree, not the sequence.
//!
//! Nearest poses for the graph are exact when there are at most `jump_exact_max` nodes;
//! beyond that they are searched among the members of the clusters nearest to the pose
//! (until `jump_candidates` frames are examined), which keeps training near-linear.

use crate::error::MethodError;
use crate::kmeans::kmeans_flat;
use crate::linalg::{mean_joint_dist, sq_dist, Logistic, Pca, TopK};
use crate::posture::{classify_sequence, describe, DEFAULT_SIT_RATIO};
use crate::store::Arrays;
use crate::{finite_pose, CapturePart, FrameStepper};
use decode::GraphDecoder;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;
use you2me_core::format::SequenceData;
use you2me_core::{Capture, JointSet, MethodId, Pose};

mod decode;

/// Numbers per frame in the homography stack (15 homographies x 9).
pub const M_DIM: usize = 135;
/// At most this many frames are used to fit the principal axes (evenly spaced).
const PCA_ROWS: usize = 20_000;
/// Clamp of standardised inputs.
const Z_CLAMP: f64 = 10.0;
/// p(sit) is kept within [P_SIT_FLOOR, 1 - P_SIT_FLOOR] so one cue can never forbid a state.
const P_SIT_FLOOR: f64 = 0.01;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Quantisation {
    /// One clustering of the whole pose (`motiongraph`).
    Full,
    /// Upper and lower body clustered separately (`motiongraph2`).
    Split,
}

impl Quantisation {
    pub fn method(self) -> &'static str {
        match self {
            Quantisation::Full => MethodId::MotionGraph.name(),
            Quantisation::Split => MethodId::MotionGraph2.name(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GraphConfig {
    /// Full-body clusters (`motiongraph`).
    pub k: usize,
    /// Upper-body clusters (`motiongraph2`).
    pub k_upper: usize,
    /// Lower-body clusters (`motiongraph2`).
    pub k_lower: usize,
    pub kmeans_iters: usize,
    /// Principal axes kept of the motion features.
    pub pca_dims: usize,
    /// Half-width (frames) of the window mean of m_t joined to m_t.
    pub window: usize,
    /// Half-width (frames) of the motion statistics behind the motion-based sit cue.
    pub sit_window: usize,
    /// Half-width (frames) over which scene-based sit logits are averaged.
    pub scene_smooth: usize,
    /// Feature neighbours voting for each frame.
    pub knn: usize,
    /// Probability mass spread uniformly over all clusters.
    pub smoothing: f64,
    /// Nearest poses reachable by a jump from each node.
    pub jump_k: usize,
    /// Frames examined per node when the graph is built approximately.
    pub jump_candidates: usize,
    /// Up to this many nodes the graph's nearest poses are found exactly.
    pub jump_exact_max: usize,
    /// Best paths from which the frame's feature neighbours may be reached.
    pub feature_jump_sources: usize,
    /// Fixed cost of a jump.
    pub alpha: f64,
    /// Cost of a jump per shoulder width of mean joint distance.
    pub beta: f64,
    /// Weight of the transition costs against the per-frame costs.
    pub lambda: f64,
    /// Paths kept per frame by the Viterbi search.
    pub beam: usize,
    /// Weight of -log p(sit state).
    pub sit_weight: f64,
    /// Posture rule (see `posture`).
    pub sit_ratio: f64,
    pub logistic_iters: usize,
    /// L2 penalty of the sit classifiers. 1e-2 rather than less: with uninformative motion the
    /// long-window statistics are easy to overfit (few independent windows), and an
    /// over-confident cue is worse than none.
    pub logistic_l2: f64,
    /// At most this many training frames (evenly spaced) fit each sit classifier.
    pub logistic_rows: usize,
}

impl Default for GraphConfig {
    fn default() -> Self {
        GraphConfig {
            k: 500,
            k_upper: 700,
            k_lower: 100,
            kmeans_iters: 30,
            pca_dims: 32,
            window: 15,
            sit_window: 45,
            scene_smooth: 5,
            knn: 16,
            smoothing: 0.1,
            jump_k: 10,
            jump_candidates: 256,
            jump_exact_max: 2048,
            feature_jump_sources: 32,
            alpha: 2.0,
            beta: 4.0,
            lambda: 1.0,
            beam: 200,
            sit_weight: 1.0,
            sit_ratio: DEFAULT_SIT_RATIO,
            logistic_iters: 300,
            logistic_l2: 1e-2,
            logistic_rows: 6000,
        }
    }
}

impl GraphConfig {
    pub fn validate(&self, method: &str) -> Result<(), MethodError> {
        let err = |m: String| Err(MethodError::config(method, m));
        for (name, v) in [
            ("k", self.k),
            ("k_upper", self.k_upper),
            ("k_lower", self.k_lower),
            ("pca_dims", self.pca_dims),
            ("knn", self.knn),
            ("beam", self.beam),
            ("logistic_rows", self.logistic_rows),
            ("jump_candidates", self.jump_candidates),
        ] {
            if v == 0 {
                return err(format!("{name} must be at least 1"));
            }
        }
        for (name, v, max) in [
            ("k", self.k, 100_000),
            ("k_upper", self.k_upper, 100_000),
            ("k_lower", self.k_lower, 100_000),
            ("knn", self.knn, 4096),
            ("beam", self.beam, 100_000),
            ("jump_k", self.jump_k, 1024),
            ("window", self.window, 100_000),
            ("sit_window", self.sit_window, 100_000),
            ("scene_smooth", self.scene_smooth, 100_000),
        ] {
            if v > max {
                return err(format!("{name} = {v} is larger than the supported {max}"));
            }
        }
        for (name, v) in [
            ("alpha", self.alpha),
            ("beta", self.beta),
            ("lambda", self.lambda),
            ("sit_weight", self.sit_weight),
            ("logistic_l2", self.logistic_l2),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return err(format!("{name} must be a finite number >= 0, got {v}"));
            }
        }
        if !(self.smoothing > 0.0 && self.smoothing <= 1.0) {
            return err(format!(
                "smoothing must be in (0, 1], got {}",
                self.smoothing
            ));
        }
        if !(self.sit_ratio.is_finite() && self.sit_ratio > 0.0) {
            return err(format!(
                "sit_ratio must be a positive number, got {}",
                self.sit_ratio
            ));
        }
        Ok(())
    }
}

/// Standardisation and projection of the homography features.
#[derive(Debug, Clone)]
struct FeatureSpace {
    m_mean: Vec<f64>,
    /// 0 where the training value was constant (H11 = 1, for example).
    m_inv: Vec<f64>,
    window: usize,
    pca_mean: Vec<f64>,
    pca_axes: Vec<f64>,
    d: usize,
}

/// Check a sequence's homography stack: one 135-vector per frame.
fn check_homography(seq: &SequenceData) -> Result<(), MethodError> {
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
fn prefix(x: &[f64], t: usize, dim: usize, square: bool) -> Vec<f64> {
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
fn window_bounds(i: usize, t: usize, w: usize) -> (usize, usize) {
    (i.saturating_sub(w), (i + w + 1).min(t))
}

impl FeatureSpace {
    fn standardise(&self, seq: &SequenceData) -> Vec<f64> {
        seq.homography
            .iter()
            .flat_map(|h| self.standardise_row(h))
            .collect()
    }

    /// One frame's standardised homography numbers (0 for a non-finite one).
    fn standardise_row(&self, h: &[f64]) -> Vec<f64> {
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
    fn raw_row(&self, z: &[f64], pre: &[f64], t: usize, i: usize, out: &mut [f64]) {
        out[..M_DIM].copy_from_slice(&z[i * M_DIM..(i + 1) * M_DIM]);
        let (a, b) = window_bounds(i, t, self.window);
        let inv = 1.0 / (b - a) as f64;
        for d in 0..M_DIM {
            out[M_DIM + d] = (pre[b * M_DIM + d] - pre[a * M_DIM + d]) * inv;
        }
    }

    /// Projected features, `t x d`.
    fn project(&self, z: &[f64], t: usize) -> Vec<f64> {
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
fn motion_stats(y: &[f64], t: usize, d: usize, w: usize) -> Vec<f64> {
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
fn scene_rows(seq: &SequenceData, dim: usize) -> Option<Vec<f64>> {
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

#[derive(Debug, Clone)]
struct SitModel {
    /// Used when training had a single posture: a constant probability.
    constant: Option<f64>,
    from_motion: Option<Logistic>,
    from_scene: Option<(usize, Logistic)>,
    scene_smooth: usize,
    sit_window: usize,
}

/// One capture's trained motion graph.
pub struct GraphPart {
    quant: Quantisation,
    cfg: GraphConfig,
    /// 3 x joints.
    pdim: usize,
    n: usize,
    /// `n x pdim`: the training poses (nodes).
    poses: Vec<f64>,
    /// Whether node i + 1 is the next frame of node i's training sequence.
    has_next: Vec<bool>,
    /// Full-body (or upper-body) cluster of each node.
    labels: Vec<u32>,
    k: usize,
    /// Lower-body cluster of each node (`Split` only).
    labels_lower: Vec<u32>,
    k_lower: usize,
    sit: Vec<bool>,
    /// `n x d`: the nodes' projected motion features.
    node_feat: Vec<f64>,
    /// CSR lists of the nearest poses of each node and their distances.
    jump_off: Vec<u32>,
    jump_idx: Vec<u32>,
    jump_dist: Vec<f64>,
    fs: FeatureSpace,
    sitm: SitModel,
}

/// A per-frame cost table: the voted clusters and their costs, everything else `default`.
struct Unary {
    voted: Vec<(u32, f64)>,
    default: f64,
}

impl Unary {
    fn from_votes(votes: &[(u32, f64)], k: usize, eps: f64) -> Unary {
        let mut merged: Vec<(u32, f64)> = Vec::with_capacity(votes.len());
        for &(c, w) in votes {
            match merged.iter_mut().find(|(m, _)| *m == c) {
                Some(m) => m.1 += w,
                None => merged.push((c, w)),
            }
        }
        let total: f64 = merged.iter().map(|m| m.1).sum();
        let floor = eps / k.max(1) as f64;
        let voted = merged
            .into_iter()
            .map(|(c, w)| {
                (
                    c,
                    -(((1.0 - eps) * w / total.max(f64::MIN_POSITIVE)) + floor).ln(),
                )
            })
            .collect();
        Unary {
            voted,
            default: -floor.ln(),
        }
    }
    #[inline]
    fn cost(&self, c: u32) -> f64 {
        for &(m, v) in &self.voted {
            if m == c {
                return v;
            }
        }
        self.default
    }
}

fn seed_stream(seed: u64, stream: u64) -> u64 {
    // splitmix64 of (seed, stream): independent k-means seeds for the full/upper/lower parts.
    let mut z = seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn part_dims(joints: &[usize]) -> Vec<usize> {
    joints
        .iter()
        .flat_map(|&j| [3 * j, 3 * j + 1, 3 * j + 2])
        .collect()
}

fn gather(poses: &[f64], pdim: usize, dims: &[usize]) -> Vec<f64> {
    poses
        .chunks_exact(pdim)
        .flat_map(|p| dims.iter().map(move |&d| p[d]))
        .collect()
}

/// Members of each cluster as CSR (offsets, indices in node order).
fn members(labels: &[u32], k: usize) -> (Vec<usize>, Vec<u32>) {
    let mut count = vec![0usize; k + 1];
    for &l in labels {
        count[l as usize + 1] += 1;
    }
    for i in 0..k {
        count[i + 1] += count[i];
    }
    let mut fill = count.clone();
    let mut idx = vec![0u32; labels.len()];
    for (i, &l) in labels.iter().enumerate() {
        idx[fill[l as usize]] = i as u32;
        fill[l as usize] += 1;
    }
    (count, idx)
}

/// A clustering as the graph builder needs it.
struct Index {
    centroids: Vec<f64>,
    dims: Vec<usize>,
    offsets: Vec<usize>,
    members: Vec<u32>,
    quota: usize,
}

impl Index {
    /// Members of the clusters nearest to `pose` until `quota` frames are collected.
    fn candidates(&self, pose: &[f64], out: &mut Vec<u32>) {
        let dim = self.dims.len();
        let x: Vec<f64> = self.dims.iter().map(|&d| pose[d]).collect();
        let mut order: Vec<(f64, usize)> = self
            .centroids
            .chunks_exact(dim)
            .enumerate()
            .map(|(c, cent)| (sq_dist(&x, cent), c))
            .collect();
        order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut got = 0;
        for (_, c) in order {
            let m = &self.members[self.offsets[c]..self.offsets[c + 1]];
            out.extend_from_slice(m);
            got += m.len();
            if got >= self.quota {
                break;
            }
        }
    }
}

/// The method's card parameters for one capture.
pub type Params = serde_json::Value;

pub fn train(
    quant: Quantisation,
    capture: Capture,
    seqs: &[&SequenceData],
    cfg: &GraphConfig,
    seed: u64,
) -> Result<(GraphPart, Params), MethodError> {
    let method = quant.method();
    let set = capture.joint_set();
    let j = set.len();
    let pdim = 3 * j;
    for s in seqs {
        check_homography(s)?;
    }
    let total_frames: usize = seqs.iter().map(|s| s.frames()).sum();
    if total_frames == 0 {
        return Err(MethodError::training(
            method,
            capture,
            "the training sequences have no frames",
        ));
    }

    // 1. Standardisation of m_t over every training frame (finite values only).
    let mut sum = vec![0.0; M_DIM];
    let mut sum2 = vec![0.0; M_DIM];
    let mut cnt = vec![0usize; M_DIM];
    for s in seqs {
        for h in &s.homography {
            for d in 0..M_DIM {
                if h[d].is_finite() {
                    sum[d] += h[d];
                    cnt[d] += 1;
                }
            }
        }
    }
    let m_mean: Vec<f64> = (0..M_DIM)
        .map(|d| {
            if cnt[d] > 0 {
                sum[d] / cnt[d] as f64
            } else {
                0.0
            }
        })
        .collect();
    for s in seqs {
        for h in &s.homography {
            for d in 0..M_DIM {
                if h[d].is_finite() {
                    let c = h[d] - m_mean[d];
                    sum2[d] += c * c;
                }
            }
        }
    }
    let m_inv: Vec<f64> = (0..M_DIM)
        .map(|d| {
            let sd = if cnt[d] > 0 {
                (sum2[d] / cnt[d] as f64).sqrt()
            } else {
                0.0
            };
            if sd > 1e-9 {
                1.0 / sd
            } else {
                0.0
            }
        })
        .collect();
    let mut fs = FeatureSpace {
        m_mean,
        m_inv,
        window: cfg.window,
        pca_mean: vec![],
        pca_axes: vec![],
        d: 0,
    };
    let zs: Vec<Vec<f64>> = seqs.iter().map(|s| fs.standardise(s)).collect();

    // 2. Principal axes of (z_t, window mean), fitted on evenly spaced frames.
    let stride = total_frames.div_ceil(PCA_ROWS).max(1);
    let mut rows = Vec::new();
    let mut row = vec![0.0; 2 * M_DIM];
    let mut g = 0usize;
    for (s, z) in seqs.iter().zip(&zs) {
        let t = s.frames();
        let pre = prefix(z, t, M_DIM, false);
        for i in 0..t {
            if g.is_multiple_of(stride) {
                fs.raw_row(z, &pre, t, i, &mut row);
                rows.extend_from_slice(&row);
            }
            g += 1;
        }
    }
    let pca = Pca::fit(&rows, 2 * M_DIM, cfg.pca_dims).ok_or_else(|| {
        MethodError::training(
            method,
            capture,
            "principal axes of the motion features did not converge",
        )
    })?;
    drop(rows);
    fs.pca_mean = pca.mean;
    fs.pca_axes = pca.axes;
    fs.d = pca.out_dim;
    let d = fs.d;

    // 3. Nodes: training frames with a finite pose.
    let mut poses = Vec::new();
    let mut has_next = Vec::new();
    let mut sit = Vec::new();
    let mut node_feat = Vec::new();
    let mut node_stats = Vec::new();
    let scene_dim = seqs
        .first()
        .and_then(|s| s.scene.as_ref())
        .and_then(|v| v.first())
        .map(|v| v.len())
        .filter(|&n| n > 0 && seqs.iter().all(|s| scene_rows(s, n).is_some()));
    let mut node_scene = Vec::new();
    let mut skipped = 0usize;
    let mut leg_refs = Vec::new();
    for (s, z) in seqs.iter().zip(&zs) {
        let t = s.frames();
        let y = fs.project(z, t);
        let stats = motion_stats(&y, t, d, cfg.sit_window);
        let scene = scene_dim.and_then(|n| scene_rows(s, n));
        let (labels, leg) = classify_sequence(set, &s.wearer_pc, cfg.sit_ratio);
        leg_refs.push(leg);
        let mut prev_node: Option<usize> = None;
        for i in 0..t {
            let pose = &s.wearer_pc[i];
            let (true, Some(sitting)) = (finite_pose(pose, j), labels[i]) else {
                skipped += 1;
                prev_node = None;
                continue;
            };
            let node = sit.len();
            if prev_node.is_some() {
                has_next[node - 1] = true;
            }
            has_next.push(false);
            prev_node = Some(node);
            poses.extend(pose.iter().flat_map(|p| p.iter().copied()));
            sit.push(sitting);
            node_feat.extend_from_slice(&y[i * d..(i + 1) * d]);
            node_stats.extend_from_slice(&stats[i * 2 * d..(i + 1) * 2 * d]);
            if let (Some(n), Some(sc)) = (scene_dim, &scene) {
                node_scene.extend_from_slice(&sc[i * n..(i + 1) * n]);
            }
        }
    }
    let n = sit.len();
    if n == 0 {
        return Err(MethodError::training(
            method,
            capture,
            format!("none of the {total_frames} training frames has a finite pose"),
        ));
    }

    // 4. Quantisation.
    let (labels, k, labels_lower, k_lower, quant_params, index_parts) = match quant {
        Quantisation::Full => {
            let km = kmeans_flat(&poses, pdim, cfg.k, cfg.kmeans_iters, seed_stream(seed, 1))?;
            let labels: Vec<u32> = km.assignment.iter().map(|&a| a as u32).collect();
            let p = serde_json::json!({
                "k_requested": cfg.k, "k": km.k(), "kmeans_iterations": km.iterations,
                "kmeans_converged": km.converged, "kmeans_inertia": km.inertia,
                "kmeans_seed_stream": 1,
            });
            let flat: Vec<f64> = km.centroids.concat();
            let k = km.k();
            (
                labels,
                k,
                vec![],
                0,
                p,
                vec![(flat, (0..pdim).collect::<Vec<_>>(), k)],
            )
        }
        Quantisation::Split => {
            let ud = part_dims(set.upper());
            let ld = part_dims(set.lower());
            let ku = kmeans_flat(
                &gather(&poses, pdim, &ud),
                ud.len(),
                cfg.k_upper,
                cfg.kmeans_iters,
                seed_stream(seed, 2),
            )?;
            let kl = kmeans_flat(
                &gather(&poses, pdim, &ld),
                ld.len(),
                cfg.k_lower,
                cfg.kmeans_iters,
                seed_stream(seed, 3),
            )?;
            let p = serde_json::json!({
                "k_upper_requested": cfg.k_upper, "k_upper": ku.k(), "k_lower_requested": cfg.k_lower, "k_lower": kl.k(),
                "kmeans_iterations": [ku.iterations, kl.iterations],
                "kmeans_converged": [ku.converged, kl.converged],
                "kmeans_inertia": [ku.inertia, kl.inertia],
                "kmeans_seed_streams": [2, 3],
                "upper_joints": set.upper().iter().map(|&i| set.names()[i]).collect::<Vec<_>>(),
                "lower_joints": set.lower().iter().map(|&i| set.names()[i]).collect::<Vec<_>>(),
            });
            let lu: Vec<u32> = ku.assignment.iter().map(|&a| a as u32).collect();
            let ll: Vec<u32> = kl.assignment.iter().map(|&a| a as u32).collect();
            let (kuk, klk) = (ku.k(), kl.k());
            (
                lu,
                kuk,
                ll,
                klk,
                p,
                vec![
                    (ku.centroids.concat(), ud, kuk),
                    (kl.centroids.concat(), ld, klk),
                ],
            )
        }
    };

    // 5. The motion graph's jumps: nearest poses of every node.
    let jump_k = cfg.jump_k.min(n.saturating_sub(1));
    let exact = n <= cfg.jump_exact_max;
    let label_sets: Vec<&[u32]> = match quant {
        Quantisation::Full => vec![&labels],
        Quantisation::Split => vec![&labels, &labels_lower],
    };
    let indexes: Vec<Index> = index_parts
        .into_iter()
        .zip(&label_sets)
        .map(|((centroids, dims, k), lab)| {
            let (offsets, members) = members(lab, k);
            Index {
                centroids,
                dims,
                offsets,
                members,
                quota: cfg.jump_candidates.div_ceil(label_sets.len()),
            }
        })
        .collect();
    let pose_of = |i: usize| &poses[i * pdim..(i + 1) * pdim];
    let lists: Vec<Vec<(f64, u32)>> = (0..n)
        .into_par_iter()
        .map(|a| {
            let pa = pose_of(a);
            let mut top = TopK::new(jump_k);
            if exact {
                for b in 0..n {
                    if b != a {
                        top.push(mean_joint_dist(pa, pose_of(b)), b as u32);
                    }
                }
            } else {
                let mut cand = Vec::with_capacity(cfg.jump_candidates * 2);
                for ix in &indexes {
                    ix.candidates(pa, &mut cand);
                }
                cand.sort_unstable();
                cand.dedup();
                for &b in &cand {
                    if b as usize != a {
                        top.push(mean_joint_dist(pa, pose_of(b as usize)), b);
                    }
                }
            }
            top.into_sorted()
        })
        .collect();
    let mut jump_off = Vec::with_capacity(n + 1);
    let mut jump_idx = Vec::new();
    let mut jump_dist = Vec::new();
    jump_off.push(0u32);
    for l in &lists {
        for &(dd, b) in l {
            jump_idx.push(b);
            jump_dist.push(dd);
        }
        jump_off.push(jump_idx.len() as u32);
    }
    drop(lists);
    drop(indexes);

    // 6. Sit/stand cue.
    let sitting = sit.iter().filter(|s| **s).count();
    let pick = |rows: usize| -> Vec<usize> {
        let stride = rows.div_ceil(cfg.logistic_rows).max(1);
        (0..rows).step_by(stride).collect()
    };
    let fit = |x: &[f64], dim: usize, keep: &dyn Fn(usize) -> bool| -> (Logistic, f64) {
        let idx: Vec<usize> = pick(n).into_iter().filter(|&i| keep(i)).collect();
        let xs: Vec<f64> = idx
            .iter()
            .flat_map(|&i| x[i * dim..(i + 1) * dim].iter().copied())
            .collect();
        let ys: Vec<bool> = idx.iter().map(|&i| sit[i]).collect();
        let model = Logistic::fit(&xs, dim, &ys, cfg.logistic_iters, cfg.logistic_l2);
        let correct = (0..n)
            .filter(|&i| (model.logit(&x[i * dim..(i + 1) * dim]) > 0.0) == sit[i])
            .count();
        (model, correct as f64 / n as f64)
    };
    let mut sit_params = serde_json::Map::new();
    let sitm = if sitting == 0 || sitting == n {
        sit_params.insert(
            "cue".into(),
            "constant (training frames are all one posture)".into(),
        );
        SitModel {
            constant: Some(sitting as f64 / n as f64),
            from_motion: None,
            from_scene: None,
            scene_smooth: cfg.scene_smooth,
            sit_window: cfg.sit_window,
        }
    } else {
        let (motion, acc_m) = fit(&node_stats, 2 * d, &|_| true);
        sit_params.insert("motion_classifier_train_accuracy".into(), acc_m.into());
        let scene = scene_dim.map(|dim| {
            let finite = |i: usize| {
                node_scene[i * dim..(i + 1) * dim]
                    .iter()
                    .all(|v| v.is_finite())
            };
            let (model, acc) = fit(&node_scene, dim, &finite);
            sit_params.insert("scene_classifier_train_accuracy".into(), acc.into());
            sit_params.insert("scene_dim".into(), dim.into());
            (dim, model)
        });
        sit_params.insert(
            "cue".into(),
            if scene.is_some() {
                "logistic regression on the scene feature s_t when the sequence has one, else on motion statistics"
            } else {
                "logistic regression on motion statistics (not every training sequence has a scene feature of one dimension)"
            }
            .into(),
        );
        SitModel {
            constant: None,
            from_motion: Some(motion),
            from_scene: scene,
            scene_smooth: cfg.scene_smooth,
            sit_window: cfg.sit_window,
        }
    };
    drop(node_stats);
    drop(node_scene);

    let jump_mean = if jump_dist.is_empty() {
        0.0
    } else {
        jump_dist.iter().sum::<f64>() / jump_dist.len() as f64
    };
    let params = serde_json::json!({
        "sequences": seqs.len(),
        "frames": total_frames,
        "nodes": n,
        "skipped_frames": skipped,
        "sitting_nodes": sitting,
        "posture_rule": describe(set, cfg.sit_ratio),
        "leg_length_per_sequence": seqs.iter().zip(&leg_refs).map(|(s, l)| serde_json::json!([s.meta.sequence, l])).collect::<Vec<_>>(),
        "quantisation": quant_params,
        "features": {
            "input": "homography stack m_t (135), standardised, clamped to +-10, joined with its window mean",
            "window_half_width": cfg.window,
            "pca_dims": d,
            "pca_explained_variance": pca.explained,
            "pca_fit_frames": total_frames.div_ceil(stride),
        },
        "classifier": {
            "kind": "k-nearest-neighbour vote over training frames, Gaussian weights (bandwidth = k-th neighbour distance)",
            "knn": cfg.knn,
            "smoothing": cfg.smoothing,
        },
        "sit_cue": serde_json::Value::Object(sit_params),
        "graph": {
            "jump_k": jump_k,
            "nearest_poses": if exact { "exact" } else { "approximate (members of the nearest clusters)" },
            "jump_candidates": cfg.jump_candidates,
            "mean_jump_distance": jump_mean,
            "distance": "mean joint distance, shoulder widths",
        },
        "decoding": {
            "alpha": cfg.alpha, "beta": cfg.beta, "lambda": cfg.lambda, "beam": cfg.beam,
            "sit_weight": cfg.sit_weight, "feature_jump_sources": cfg.feature_jump_sources,
        },
        "kmeans_seed": seed,
    });
    let part = GraphPart {
        quant,
        cfg: cfg.clone(),
        pdim,
        n,
        poses,
        has_next,
        labels,
        k,
        labels_lower,
        k_lower,
        sit,
        node_feat,
        jump_off,
        jump_idx,
        jump_dist,
        fs,
        sitm,
    };
    Ok((part, params))
}

/// What `<capture>.json` records beside the arrays in `<capture>.bin`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GraphMeta {
    pub format: u32,
    pub method: String,
    pub capture: Capture,
    pub joint_set: JointSet,
    pub quantisation: Quantisation,
    pub config: GraphConfig,
    pub nodes: usize,
    pub k: usize,
    pub k_lower: usize,
    pub feature_dims: usize,
    pub window: usize,
    pub sit_constant: Option<f64>,
    pub sit_motion: bool,
    pub sit_scene_dim: Option<usize>,
}

fn put_logistic(a: &mut Arrays, prefix: &str, l: &Logistic) {
    a.put(&format!("{prefix}.mean"), l.mean.clone());
    a.put(&format!("{prefix}.inv_scale"), l.inv_scale.clone());
    a.put(&format!("{prefix}.weights"), l.weights.clone());
    a.put(&format!("{prefix}.bias"), vec![l.bias]);
}

fn take_logistic(
    a: &mut Arrays,
    path: &Path,
    prefix: &str,
    dim: usize,
) -> Result<Logistic, MethodError> {
    Ok(Logistic {
        mean: a.take_finite(path, &format!("{prefix}.mean"), Some(dim))?,
        inv_scale: a.take_finite(path, &format!("{prefix}.inv_scale"), Some(dim))?,
        weights: a.take_finite(path, &format!("{prefix}.weights"), Some(dim))?,
        bias: a.take_finite(path, &format!("{prefix}.bias"), Some(1))?[0],
    })
}

impl GraphPart {
    pub fn save(&self, json: &Path, bin: &Path, capture: Capture) -> Result<(), MethodError> {
        let meta = GraphMeta {
            format: 1,
            method: self.quant.method().into(),
            capture,
            joint_set: capture.joint_set(),
            quantisation: self.quant,
            config: self.cfg.clone(),
            nodes: self.n,
            k: self.k,
            k_lower: self.k_lower,
            feature_dims: self.fs.d,
            window: self.fs.window,
            sit_constant: self.sitm.constant,
            sit_motion: self.sitm.from_motion.is_some(),
            sit_scene_dim: self.sitm.from_scene.as_ref().map(|s| s.0),
        };
        let mut a = Arrays::default();
        a.put("poses", self.poses.clone());
        a.put(
            "has_next",
            self.has_next.iter().map(|&b| b as u8 as f64).collect(),
        );
        a.put_u32("labels", &self.labels);
        a.put_u32("labels_lower", &self.labels_lower);
        a.put("sit", self.sit.iter().map(|&b| b as u8 as f64).collect());
        a.put("node_feat", self.node_feat.clone());
        a.put_u32("jump_off", &self.jump_off);
        a.put_u32("jump_idx", &self.jump_idx);
        a.put("jump_dist", self.jump_dist.clone());
        a.put("m_mean", self.fs.m_mean.clone());
        a.put("m_inv", self.fs.m_inv.clone());
        a.put("pca_mean", self.fs.pca_mean.clone());
        a.put("pca_axes", self.fs.pca_axes.clone());
        if let Some(l) = &self.sitm.from_motion {
            put_logistic(&mut a, "sit_motion", l);
        }
        if let Some((_, l)) = &self.sitm.from_scene {
            put_logistic(&mut a, "sit_scene", l);
        }
        a.write(bin)?;
        crate::store::write_json(json, &meta)
    }

    pub fn load(
        json: &Path,
        bin: &Path,
        quant: Quantisation,
        capture: Capture,
    ) -> Result<GraphPart, MethodError> {
        let meta: GraphMeta = crate::store::read_json(json)?;
        let set = capture.joint_set();
        if meta.format != 1
            || meta.quantisation != quant
            || meta.capture != capture
            || meta.joint_set != set
        {
            return Err(MethodError::artifact(
                json,
                format!(
                    "holds a {} {} model (format {}), expected {} {capture}",
                    meta.method,
                    meta.capture,
                    meta.format,
                    quant.method()
                ),
            ));
        }
        meta.config
            .validate(quant.method())
            .map_err(|e| MethodError::artifact(json, e.to_string()))?;
        let (n, d, pdim) = (meta.nodes, meta.feature_dims, 3 * set.len());
        if n == 0
            || meta.k == 0
            || d == 0
            || d > 2 * M_DIM
            || (quant == Quantisation::Split && meta.k_lower == 0)
        {
            return Err(MethodError::artifact(
                json,
                "empty model (no nodes, clusters or features)",
            ));
        }
        let mut a = Arrays::read(bin)?;
        let p = bin;
        let flag = |v: Vec<f64>, name: &str| -> Result<Vec<bool>, MethodError> {
            v.iter()
                .map(|&x| match x {
                    0.0 => Ok(false),
                    1.0 => Ok(true),
                    _ => Err(MethodError::artifact(
                        p,
                        format!("array `{name}` must hold 0 or 1"),
                    )),
                })
                .collect()
        };
        let poses = a.take_finite(p, "poses", Some(n * pdim))?;
        let has_next = flag(a.take(p, "has_next", Some(n))?, "has_next")?;
        if has_next[n - 1] {
            return Err(MethodError::artifact(
                p,
                "the last node cannot have a successor",
            ));
        }
        let labels = a.take_u32(p, "labels", Some(n), meta.k as u64)?;
        let labels_lower = match quant {
            Quantisation::Full => a.take_u32(p, "labels_lower", Some(0), 1)?,
            Quantisation::Split => a.take_u32(p, "labels_lower", Some(n), meta.k_lower as u64)?,
        };
        let sit = flag(a.take(p, "sit", Some(n))?, "sit")?;
        let node_feat = a.take_finite(p, "node_feat", Some(n * d))?;
        let jump_off = a.take_u32(p, "jump_off", Some(n + 1), u32::MAX as u64 + 1)?;
        let jump_idx = a.take_u32(p, "jump_idx", None, n as u64)?;
        let jump_dist = a.take_finite(p, "jump_dist", Some(jump_idx.len()))?;
        if jump_off[0] != 0
            || jump_off.windows(2).any(|w| w[0] > w[1])
            || jump_off[n] as usize != jump_idx.len()
        {
            return Err(MethodError::artifact(
                p,
                "array `jump_off` is not a valid offset table",
            ));
        }
        let fs = FeatureSpace {
            m_mean: a.take_finite(p, "m_mean", Some(M_DIM))?,
            m_inv: a.take_finite(p, "m_inv", Some(M_DIM))?,
            window: meta.window,
            pca_mean: a.take_finite(p, "pca_mean", Some(2 * M_DIM))?,
            pca_axes: a.take_finite(p, "pca_axes", Some(d * 2 * M_DIM))?,
            d,
        };
        let from_motion = if meta.sit_motion {
            Some(take_logistic(&mut a, p, "sit_motion", 2 * d)?)
        } else {
            None
        };
        let from_scene = match meta.sit_scene_dim {
            Some(dim) => Some((dim, take_logistic(&mut a, p, "sit_scene", dim)?)),
            None => None,
        };
        if let Some(c) = meta.sit_constant {
            if !(0.0..=1.0).contains(&c) {
                return Err(MethodError::artifact(
                    json,
                    "sit_constant must be a probability",
                ));
            }
        } else if from_motion.is_none() {
            return Err(MethodError::artifact(
                json,
                "the model has no sit/stand cue",
            ));
        }
        Ok(GraphPart {
            quant,
            sitm: SitModel {
                constant: meta.sit_constant,
                from_motion,
                from_scene,
                scene_smooth: meta.config.scene_smooth,
                sit_window: meta.config.sit_window,
            },
            cfg: meta.config,
            pdim,
            n,
            poses,
            has_next,
            labels,
            k: meta.k,
            labels_lower,
            k_lower: meta.k_lower,
            sit,
            node_feat,
            jump_off,
            jump_idx,
            jump_dist,
            fs,
        })
    }

    #[inline]
    fn pose(&self, i: usize) -> &[f64] {
        &self.poses[i * self.pdim..(i + 1) * self.pdim]
    }

    /// Node that a path at `f` moves on from: its successor, or itself at a sequence's end.
    #[inline]
    fn anchor(&self, f: usize) -> usize {
        if self.has_next[f] {
            f + 1
        } else {
            f
        }
    }

    /// The decoded node of every frame: the streaming decoder (`decode.rs`) given the whole
    /// sequence as one block.
    pub fn decode(&self, seq: &SequenceData) -> Result<Vec<u32>, MethodError> {
        let mut decoder = GraphDecoder::new(self);
        let mut nodes = decoder.push(seq)?;
        nodes.extend(decoder.finish()?);
        Ok(nodes)
    }

    fn poses_of(&self, nodes: &[u32]) -> Vec<Pose> {
        nodes
            .iter()
            .map(|&f| {
                self.pose(f as usize)
                    .chunks_exact(3)
                    .map(|c| [c[0], c[1], c[2]])
                    .collect()
            })
            .collect()
    }
}

/// A sequence decoded block by block: the poses of the frames settled so far.
struct GraphStepper<'a> {
    part: &'a GraphPart,
    decoder: GraphDecoder<'a>,
}

impl FrameStepper for GraphStepper<'_> {
    fn step(&mut self, block: &SequenceData) -> Result<Vec<Pose>, MethodError> {
        Ok(self.part.poses_of(&self.decoder.push(block)?))
    }
    fn finish(&mut self) -> Result<Vec<Pose>, MethodError> {
        Ok(self.part.poses_of(&self.decoder.finish()?))
    }
}

impl CapturePart for GraphPart {
    fn predict(&self, seq: &SequenceData) -> Result<Vec<Pose>, MethodError> {
        Ok(self.poses_of(&self.decode(seq)?))
    }
    fn stepper(&self) -> Option<Box<dyn FrameStepper + '_>> {
        Some(Box::new(GraphStepper {
            part: self,
            decoder: GraphDecoder::new(self),
        }))
    }
}
