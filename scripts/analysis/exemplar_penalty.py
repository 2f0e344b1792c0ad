#!/usr/bin/env python3
"""What a method that outputs training exemplars pays when its cue is weak, per capture.

    python3 scripts/analysis/exemplar_penalty.py DATA_DIR [RESULTS_DIR]

DATA_DIR is an ingested folder (an experiment's `data/<name>/data`), RESULTS_DIR the folder
of its `results/<name>/t0`. Stand outputs one pose near the training mean; MotionGraph outputs
a training frame's pose. Without any information about the test frame, a random training
frame's pose is about sqrt(2) times as far from the truth as the mean pose is (two independent
draws from the same spread). This prints that ratio on the data (mean error of the mean
training pose, and of a random training frame, over the test frames; normalised units) and,
with RESULTS_DIR, MotionGraph's all-joint error over Stand's. A MotionGraph / Stand ratio
between 1 and the random-frame ratio means its unary carries some information, not enough to
pay for outputting an exemplar. Needs the installed Python package (`pip install ./python`).
"""
import json
import os
import sys

import numpy as np
import you2me_bench as yb


def finite_frames(poses: np.ndarray) -> np.ndarray:
    return poses[np.isfinite(poses).all(axis=(1, 2))]


def main() -> None:
    if len(sys.argv) not in (2, 3):
        sys.exit(__doc__)
    data = yb.open_dataset(sys.argv[1])
    results = sys.argv[2] if len(sys.argv) == 3 else None
    rng = np.random.default_rng(0)
    for capture in ("kinect", "panoptic"):
        train = [finite_frames(s.wearer_pose()) for s in data.sequences(role="train", capture=capture)]
        test = [finite_frames(s.wearer_pose()) for s in data.sequences(role="test", capture=capture)]
        if not train or not test:
            continue
        pool = np.concatenate(train)
        mean = pool.mean(axis=0)
        truth = np.concatenate(test)
        err_mean = np.linalg.norm(truth - mean, axis=2).mean()
        draws = pool[rng.integers(0, len(pool), len(truth))]
        err_draw = np.linalg.norm(truth - draws, axis=2).mean()
        line = f"{capture}: mean training pose {err_mean:.4f}, random training frame {err_draw:.4f} (ratio {err_draw / err_mean:.2f})"
        if results:
            cm = {}
            for method in ("stand", "motiongraph"):
                with open(os.path.join(results, method, "metrics.json")) as f:
                    cm[method] = json.load(f)["captures"][capture]["overall"]["all_cm"]
            line += f"; stand {cm['stand']:.2f} cm, motiongraph {cm['motiongraph']:.2f} cm (ratio {cm['motiongraph'] / cm['stand']:.2f})"
        print(line)


if __name__ == "__main__":
    main()
