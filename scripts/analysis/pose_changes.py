#!/usr/bin/env python3
"""How often a method's predicted pose changes, per sequence: the frames whose predicted lower
(upper) body differs from the previous frame's, beside the truth's posture.

    you2me-bench eval ... --write-mcap --out R
    python3 scripts/analysis/pose_changes.py R/METHOD/predictions/kinect

A classifier that copies its fed-back previous cluster changes its prediction a few times in a
sequence whatever the wearer does. Needs the Python packages mcap and mcap-protobuf-support.
"""
import glob
import os
import sys

import numpy as np
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

# the lower-body joints of each capture's joint set (core/src/skeleton.rs)
LOWER = {25: [0, 12, 13, 14, 15, 16, 17, 18, 19], 19: [2, 6, 7, 8, 12, 13, 14]}
# hips and knees, for the knee-below-hip height (person-centric, axis 3 up)
HIPS_KNEES = {25: ([12, 16], [13, 17]), 19: ([6, 12], [7, 13])}


def skeletons(path):
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        truth, pred = [], []
        for _, _, _, msg in reader.iter_decoded_messages(topics=["/skeletons"]):
            by_id = {
                e.id: [[s.pose.position.x, s.pose.position.y, s.pose.position.z] for s in e.spheres]
                for e in msg.entities
            }
            truth.append(by_id["truth"])
            pred.append(by_id["prediction"])
    return np.array(truth), np.array(pred)


def changes(poses, joints):
    part = poses[:, joints].reshape(len(poses), -1)
    return int((np.abs(np.diff(part, axis=0)).max(axis=1) > 1e-9).sum())


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    files = sorted(glob.glob(os.path.join(sys.argv[1], "*.mcap")))
    if not files:
        sys.exit(f"{sys.argv[1]}: no predictions MCAP files (eval --write-mcap writes them)")
    print(f"{'sequence':<14} {'frames':>6} {'lower changes':>13} {'upper changes':>13} "
          f"{'knee-hip truth':>14} {'knee-hip pred':>13}")
    for path in files:
        truth, pred = skeletons(path)
        j = truth.shape[1]
        lower = LOWER[j]
        upper = [i for i in range(j) if i not in lower]
        hips, knees = HIPS_KNEES[j]
        drop = lambda p: (p[:, knees, 2].mean(axis=1) - p[:, hips, 2].mean(axis=1)).mean()
        name = os.path.basename(path)[: -len(".mcap")]
        print(f"{name:<14} {len(truth):>6} {changes(pred, lower):>13} {changes(pred, upper):>13} "
              f"{drop(truth):>14.2f} {drop(pred):>13.2f}")


if __name__ == "__main__":
    main()
