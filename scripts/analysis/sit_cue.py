#!/usr/bin/env python3
"""Whether the model's inputs tell a sitting wearer from a standing one.

Usage: python3 scripts/analysis/sit_cue.py DATA_DIR [kinect|panoptic] [--images]

DATA_DIR is an ingested data folder (an experiment's `data/main/data`). Over its conversation
and hand-game sequences (the activities where people sit), each frame is labelled sitting when
the wearer's knees are less than 0.6 shoulder widths below the hips (person-centric frame, z
up). A ridge classifier on each input (the scene feature s_t, the OpenPose keypoints o_t, both)
is trained on every sequence but one and tested on the one left out; the script prints the mean
accuracy over the left-out sequences beside the accuracy of always answering the training
frames' majority label. An input that carries the cue across sequences beats the majority.

`--images` also decodes every chest-camera frame (needs Pillow) and tests two descriptors of
the same frames that the model does not get: a 32x32 grey thumbnail, and a histogram of
gradient orientations (8 bins, magnitude-weighted, each cell normalised) over a 4x4 grid of
the 64x64 grey frame. Where the frames show the cue (a sitting wearer's own thighs at the
bottom of the view) and the scene feature does not, the descriptors beat the scene feature.
Reads the MCAPs with the `you2me_bench` Python package.
"""

import io
import os
import sys

import numpy as np

import you2me_bench as yb

# (hip, knee) joint indices, left and right: Kinect v2 and Panoptic (COCO-19) orders
LEGS = {"kinect": [(12, 13), (16, 17)], "panoptic": [(6, 7), (12, 13)]}
RIDGE = 10.0


def grey(jpeg, side):
    from PIL import Image

    img = Image.open(io.BytesIO(jpeg)).convert("L").resize((side, side), Image.BILINEAR)
    return np.asarray(img, dtype=float) / 255.0


def gradient_histograms(jpeg, grid=4, bins=8):
    g = grey(jpeg, 64)
    gy, gx = np.gradient(g)
    magnitude = np.hypot(gx, gy)
    # unsigned orientation: an edge and its reverse are one edge
    orientation = np.mod(np.arctan2(gy, gx), np.pi)
    which = np.minimum((orientation / np.pi * bins).astype(int), bins - 1)
    cell = g.shape[0] // grid
    out = []
    for r in range(grid):
        for c in range(grid):
            sl = (slice(r * cell, (r + 1) * cell), slice(c * cell, (c + 1) * cell))
            h = np.bincount(which[sl].ravel(), weights=magnitude[sl].ravel(), minlength=bins)
            out.append(h / (np.linalg.norm(h) + 1e-6))
    return np.concatenate(out)


def descriptors(seq):
    jpegs = seq.images()
    return {
        "thumb32": np.stack([grey(j, 32).ravel() for j in jpegs]),
        "gradients": np.stack([gradient_histograms(j) for j in jpegs]),
    }


def load(data_dir, capture, images=False):
    seqs = {}
    folder = os.path.join(data_dir, capture)
    for f in sorted(os.listdir(folder)):
        if not f.endswith(".mcap"):
            continue
        s = yb.open(os.path.join(folder, f))
        if s.activity not in ("conversation", "hand_games"):
            continue
        w = s.wearer_person_centric
        drop = np.mean([w[:, knee, 2] - w[:, hip, 2] for hip, knee in LEGS[capture]], axis=0)
        keypoints = np.nan_to_num(np.asarray(s.keypoints, dtype=float).reshape(len(w), -1))
        scene = np.asarray(s.scene, dtype=float)
        seqs[f[:-5]] = {
            "sitting": drop > -0.6,
            "scene": scene,
            "keypoints": keypoints,
            "both": np.hstack([scene, keypoints]),
        }
        if images:
            seqs[f[:-5]].update(descriptors(s))
    return seqs


def leave_one_out(seqs, feature):
    accuracy, majority = [], []
    for held in seqs:
        train = [k for k in seqs if k != held]
        x = np.vstack([seqs[k][feature] for k in train])
        y = np.concatenate([seqs[k]["sitting"] for k in train]).astype(float)
        mu, sd = x.mean(0), x.std(0) + 1e-6
        a = np.hstack([(x - mu) / sd, np.ones((len(x), 1))])
        w = np.linalg.solve(a.T @ a + RIDGE * np.eye(a.shape[1]), a.T @ (y - 0.5))
        xt, yt = seqs[held][feature], seqs[held]["sitting"]
        guess = np.hstack([(xt - mu) / sd, np.ones((len(xt), 1))]) @ w > 0
        accuracy.append(np.mean(guess == yt))
        majority.append(np.mean(yt == (y.mean() > 0.5)))
    return float(np.mean(accuracy)), float(np.mean(majority))


def main():
    args = [a for a in sys.argv[1:] if a != "--images"]
    images = len(args) < len(sys.argv) - 1
    if len(args) not in (1, 2):
        sys.exit(__doc__)
    capture = args[1] if len(args) == 2 else "kinect"
    if capture not in LEGS:
        sys.exit(f"capture must be kinect or panoptic, not {capture}")
    seqs = load(args[0], capture, images)
    if len(seqs) < 3:
        sys.exit(f"{args[0]}: {len(seqs)} conversation or hand-game sequences, need 3")
    shares = ", ".join(f"{k} {v['sitting'].mean():.2f}" for k, v in seqs.items())
    print(f"{capture}: {len(seqs)} sequences; sitting share: {shares}")
    features = ["scene", "keypoints", "both"] + (["thumb32", "gradients"] if images else [])
    for feature in features:
        acc, base = leave_one_out(seqs, feature)
        print(f"{feature:>9}: leave-one-sequence-out accuracy {acc:.3f}, majority {base:.3f}")


if __name__ == "__main__":
    main()
