//! Mixed-granularity pose quantisation (paper Sec. 3.5): k-means over the person-centric
//! upper-body joints (K_upp) and, separately, over the lower-body joints (K_bot); `ours-single`
//! clusters the whole body at once. A frame's class is a cluster per codebook, and a predicted
//! pose is the upper centroid joined with the lower centroid.
//!
//! Quantisation errors are reported in cm: person-centric units (shoulder widths) x 30 cm, the
//! paper's reference shoulder width.

use crate::error::ModelError;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use you2me_baselines::kmeans::kmeans_flat;
use you2me_core::{PersonCentricPose, Pose};

/// Centimetres per person-centric unit (one shoulder width = 30 cm, as the paper scores).
pub const CM_PER_UNIT: f64 = you2me_core::frame::REFERENCE_SHOULDER_CM;

/// How well a codebook represents its training frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QuantError {
    pub frames: usize,
    pub k_requested: usize,
    /// Fewer than requested when the data has fewer distinct poses.
    pub k: usize,
    pub iterations: usize,
    pub converged: bool,
    /// Mean over frames of the mean per-joint distance to the nearest centroid, cm.
    pub mean_joint_cm: f64,
    /// Mean over frames of the Euclidean distance of the joint vector to the nearest centroid, cm.
    pub mean_vector_cm: f64,
    /// Largest per-frame mean joint distance, cm.
    pub max_joint_cm: f64,
}

/// One k-means vocabulary over a subset of the joints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Codebook {
    /// `upper`, `lower` or `full`.
    pub name: String,
    /// Joint indices (in the joint set's order) of each centroid's x y z triples.
    pub joints: Vec<usize>,
    pub centroids: Vec<Vec<f64>>,
    /// Cluster of the average training pose (the previous-pose input at t = 0).
    pub init: usize,
    pub error: QuantError,
}

fn part_vector(pose: &[[f64; 3]], joints: &[usize]) -> Vec<f64> {
    joints
        .iter()
        .flat_map(|&j| pose[j].iter().copied())
        .collect()
}

fn joint_errors(a: &[f64], b: &[f64]) -> (f64, f64) {
    let mut mean = 0.0;
    let mut sq = 0.0;
    let joints = a.len() / 3;
    for (x, y) in a.chunks_exact(3).zip(b.chunks_exact(3)) {
        let d2 = (x[0] - y[0]).powi(2) + (x[1] - y[1]).powi(2) + (x[2] - y[2]).powi(2);
        mean += d2.sqrt();
        sq += d2;
    }
    (mean / joints.max(1) as f64, sq.sqrt())
}

impl Codebook {
    pub fn k(&self) -> usize {
        self.centroids.len()
    }

    /// Nearest centroid of a pose (lowest index on ties).
    pub fn nearest(&self, pose: &Pose) -> usize {
        let v = part_vector(pose, &self.joints);
        let mut best = (f64::INFINITY, 0usize);
        for (i, c) in self.centroids.iter().enumerate() {
            let d: f64 = c.iter().zip(&v).map(|(a, b)| (a - b) * (a - b)).sum();
            if d < best.0 {
                best = (d, i);
            }
        }
        best.1
    }

    /// Write the mean of the centroids weighted by `probs` (one per centroid) into `pose`.
    pub fn fill_mean(&self, probs: &[f32], pose: &mut [[f64; 3]]) {
        for (i, &j) in self.joints.iter().enumerate() {
            let mut p = [0.0; 3];
            for (cent, &w) in self.centroids.iter().zip(probs) {
                for k in 0..3 {
                    p[k] += f64::from(w) * cent[3 * i + k];
                }
            }
            pose[j] = p;
        }
    }

    /// Write centroid `c` into its joints of `pose`.
    pub fn fill(&self, c: usize, pose: &mut [[f64; 3]]) {
        if let Some(cent) = self.centroids.get(c) {
            for (i, &j) in self.joints.iter().enumerate() {
                pose[j] = [cent[3 * i], cent[3 * i + 1], cent[3 * i + 2]];
            }
        }
    }

    /// Fit a codebook on `poses` (all finite, all of the joint set's length); returns it and
    /// the cluster of every pose.
    pub fn fit(
        name: &str,
        joints: &[usize],
        poses: &[&PersonCentricPose],
        mean_pose: &Pose,
        k: usize,
        iters: usize,
        seed: u64,
    ) -> Result<(Codebook, Vec<u32>), ModelError> {
        let dim = 3 * joints.len();
        let flat: Vec<f64> = poses.iter().flat_map(|p| part_vector(p, joints)).collect();
        let km = kmeans_flat(&flat, dim, k, iters, seed)?;
        let errs: Vec<(f64, f64)> = (0..poses.len())
            .into_par_iter()
            .map(|i| {
                joint_errors(
                    &flat[i * dim..(i + 1) * dim],
                    &km.centroids[km.assignment[i]],
                )
            })
            .collect();
        let n = errs.len().max(1) as f64;
        let error = QuantError {
            frames: poses.len(),
            k_requested: k,
            k: km.k(),
            iterations: km.iterations,
            converged: km.converged,
            mean_joint_cm: errs.iter().map(|e| e.0).sum::<f64>() / n * CM_PER_UNIT,
            mean_vector_cm: errs.iter().map(|e| e.1).sum::<f64>() / n * CM_PER_UNIT,
            max_joint_cm: errs.iter().map(|e| e.0).fold(0.0, f64::max) * CM_PER_UNIT,
        };
        let mut cb = Codebook {
            name: name.to_string(),
            joints: joints.to_vec(),
            centroids: km.centroids,
            init: 0,
            error,
        };
        cb.init = cb.nearest(mean_pose);
        let labels = km.assignment.iter().map(|&a| a as u32).collect();
        Ok((cb, labels))
    }
}

/// Mean over frames of the mean per-joint distance (cm) between each continuous pose and the
/// pose joined from its clusters in every codebook: the best the classifier could output.
pub fn joined_error_cm(
    codebooks: &[Codebook],
    poses: &[&PersonCentricPose],
    labels: &[Vec<u32>],
) -> f64 {
    if poses.is_empty() {
        return 0.0;
    }
    // per frame in parallel, summed in frame order: a parallel sum's order (and so its last
    // bits) would change from run to run
    let per_frame: Vec<f64> = (0..poses.len())
        .into_par_iter()
        .map(|i| {
            let mut q = poses[i].clone();
            for (cb, l) in codebooks.iter().zip(labels) {
                cb.fill(l[i] as usize, &mut q);
            }
            let a: Vec<f64> = poses[i].iter().flat_map(|p| p.iter().copied()).collect();
            let b: Vec<f64> = q.iter().flat_map(|p| p.iter().copied()).collect();
            joint_errors(&a, &b).0
        })
        .collect();
    per_frame.iter().sum::<f64>() / poses.len() as f64 * CM_PER_UNIT
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_expected_pose_weighs_the_centroids() {
        let cb = Codebook {
            name: "upper".into(),
            joints: vec![1, 3],
            centroids: vec![
                vec![0.0, 0.0, 1.0, 1.0, 0.0, 0.0],
                vec![2.0, 0.0, 1.0, 3.0, 4.0, 0.0],
            ],
            init: 0,
            error: QuantError {
                frames: 2,
                k_requested: 2,
                k: 2,
                iterations: 1,
                converged: true,
                mean_joint_cm: 0.0,
                mean_vector_cm: 0.0,
                max_joint_cm: 0.0,
            },
        };
        let mut pose = vec![[9.0; 3]; 4];
        cb.fill_mean(&[0.25, 0.75], &mut pose);
        assert_eq!(
            pose,
            vec![[9.0; 3], [1.5, 0.0, 1.0], [9.0; 3], [2.5, 3.0, 0.0]]
        );
        // a one-hot is the centroid itself
        let mut one = vec![[9.0; 3]; 4];
        cb.fill_mean(&[0.0, 1.0], &mut one);
        let mut argmax = vec![[9.0; 3]; 4];
        cb.fill(1, &mut argmax);
        assert_eq!(one, argmax);
    }

    #[test]
    fn split_codebooks_rebuild_a_pose_and_report_errors() {
        // Two upper and two lower postures, every combination present.
        let mut poses = Vec::new();
        for i in 0..40 {
            let up = (i % 2) as f64;
            let low = ((i / 2) % 2) as f64;
            poses.push(PersonCentricPose::new(vec![
                [up, 0.0, 1.0],
                [0.0, up, 1.0],
                [low, 0.0, -1.0],
                [0.0, 0.0, -1.0 - low],
            ]));
        }
        let refs: Vec<&PersonCentricPose> = poses.iter().collect();
        let mean: Pose = vec![
            [0.5, 0.0, 1.0],
            [0.0, 0.5, 1.0],
            [0.5, 0.0, -1.0],
            [0.0, 0.0, -1.5],
        ];
        let (upper, lu) = Codebook::fit("upper", &[0, 1], &refs, &mean, 2, 20, 1).unwrap();
        let (lower, ll) = Codebook::fit("lower", &[2, 3], &refs, &mean, 2, 20, 1).unwrap();
        assert_eq!(upper.k(), 2);
        assert!(upper.error.mean_joint_cm < 1e-9 && lower.error.mean_vector_cm < 1e-9);
        assert!(
            joined_error_cm(
                &[upper.clone(), lower.clone()],
                &refs,
                &[lu.clone(), ll.clone()]
            ) < 1e-9
        );
        let mut rebuilt = vec![[9.0; 3]; 4];
        upper.fill(lu[3] as usize, &mut rebuilt);
        lower.fill(ll[3] as usize, &mut rebuilt);
        assert_eq!(rebuilt, poses[3].points());
        // one cluster for two postures: every frame is half a unit off on one joint
        let (one, _) = Codebook::fit("upper", &[0, 1], &refs, &mean, 1, 20, 1).unwrap();
        assert!(
            (one.error.mean_joint_cm - 0.5 * CM_PER_UNIT).abs() < 1e-9,
            "{:?}",
            one.error
        );
    }
}
