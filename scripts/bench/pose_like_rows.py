"""Pose-like rows for `you2me-bench bench kmeans`: N x 3J float64, written as .npy.

    python3 pose_like_rows.py OUT.npy ROWS JOINTS SEED

Each row is a skeleton of J joints: a fixed base pose plus smooth low-rank articulation (8
latent factors following random walks, as poses of a sequence drift) and a little joint
noise, so the rows are structured and clustered the way person-centric poses are, not
uniform noise.
"""
import sys

import numpy as np

out, rows, joints, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
rng = np.random.default_rng(seed)
base = rng.normal(0.0, 0.5, (joints, 3))
basis = rng.normal(0.0, 0.15, (8, joints * 3))
walk = np.cumsum(rng.normal(0.0, 0.05, (rows, 8)), axis=0)
walk = np.sin(walk) * 2.0  # bounded, so the factors revisit the same poses
x = base.reshape(1, -1) + walk @ basis + rng.normal(0.0, 0.01, (rows, joints * 3))
np.save(out, x.astype(np.float64))
