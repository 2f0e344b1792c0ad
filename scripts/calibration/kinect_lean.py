#!/usr/bin/env python3
"""How far Kinect ground truth leans in its sensor's axes.

    python3 scripts/calibration/kinect_lean.py SOURCE [SOURCE ...]

SOURCE is a release folder (the real one or a `synth` folder: every Kinect sequence's wearer,
`kinect/<seq>/synchronized/gt-egopose`) or one `.npy` array that
`kinect_tracking_stats.py` reads (SPIN's 49-joint order: the gt-interactee of three release
test sequences exported by Glanfaloth/TCMR_RELEASE). The release keeps the sensor's axes: x
to the sensor's left, y up, z away from it. For each sequence it prints the mean, over the
frames, of the angle of the body's long axis (ankle midpoint to Neck) against the sensor's
y: sideways, in the x-y plane, and forward, in the z-y plane (negative: the upper body
nearer the sensor). A body upright on a level floor averages close to 0 sideways whatever
it does; a sensor rolled about its optical axis adds its roll, which the person-centric
frame keeps. It also prints the roll that `ingest --level-kinect` estimates and turns out
(`you2me_ingest::level`, restated here: the lean along the hip line fitted to the hip line's
share of the sensor's x), which the sideways lean of a body turned from its sensor or seated
askew does not bias. With `synth.json` in a folder it also prints each wearer's sensor's true
roll and how far both are from it.
"""

import json
import math
import sys
from pathlib import Path

import numpy as np

from kinect_tracking_stats import load

# Kinect v2 JointType indices (reference/dataset-formats.md, section 2.1)
NECK, ANKLE_LEFT, ANKLE_RIGHT, HIP_LEFT, HIP_RIGHT = 2, 14, 18, 12, 16


def mean_lean_deg(poses):
    """Mean sideways and forward angle of the long axis, degrees, over frames x 25 x 3 poses."""
    axis = poses[:, NECK] - (poses[:, ANKLE_LEFT] + poses[:, ANKLE_RIGHT]) / 2
    side = np.degrees(np.arctan2(axis[:, 0], axis[:, 1]))
    forward = np.degrees(np.arctan2(axis[:, 2], axis[:, 1]))
    return float(np.mean(side)), float(np.mean(forward))


def level_roll_deg(poses):
    """The sensor roll `ingest --level-kinect` estimates, degrees (NaN: too few frames)."""
    axis = poses[:, NECK] - (poses[:, ANKLE_LEFT] + poses[:, ANKLE_RIGHT]) / 2
    hips = poses[:, HIP_LEFT] - poses[:, HIP_RIGHT]
    norm = np.hypot(hips[:, 0], hips[:, 2])
    with np.errstate(invalid="ignore", divide="ignore"):
        lx, lz = hips[:, 0] / norm, hips[:, 2] / norm
        lean = np.arctan2(axis[:, 0] * lx + axis[:, 2] * lz, axis[:, 1])
        ok = np.isfinite(lean) & np.isfinite(lx) & (norm > 1e-9) & (axis[:, 1] > 0)
    xx = np.sum(lx[ok] ** 2)
    if ok.sum() < 30 or xx < 0.1 * ok.sum():
        return float("nan")
    return float(np.degrees(np.sum(lx[ok] * lean[ok]) / xx))


def print_lean(name, poses, roll=None):
    side, forward = mean_lean_deg(poses)
    level = level_roll_deg(poses)
    line = f"{name:14s} {len(poses):5d} frames  sideways {side:+6.1f} deg"
    line += f"  forward {forward:+6.1f} deg  level-kinect roll {level:+6.1f} deg"
    if roll is not None:
        line += f"  sensor roll {roll:+6.1f} deg"
    print(line)
    return side, level


def release_folder(release):
    truth = {}
    synth = release / "synth.json"
    if synth.is_file():
        for seq in json.loads(synth.read_text())["sequences"]:
            if seq["capture"] == "kinect":
                # the wearer's sensor is the first of the two; a level one has no roll_rad
                roll = seq["kinect_sensors"][0].get("roll_rad", 0.0)
                truth[seq["name"]] = math.degrees(roll)
    folders = sorted((release / "kinect").glob("*/synchronized/gt-egopose"))
    if not folders:
        sys.exit(f"{release}: no kinect/<seq>/synchronized/gt-egopose")
    off, level_off, rolled, side_right = [], [], 0, 0
    for folder in folders:
        name = folder.parent.parent.name
        roll = truth.get(name)
        side, level = print_lean(name, load(str(folder)), roll)
        if roll is not None:
            off.append(abs(side - roll))
            level_off.append(abs(level - roll))
        if roll:
            rolled += 1
            side_right += (side > 0) == (roll > 0)
    if off:
        summary = (
            f"sideways lean against the sensor's roll, {len(off)} sequences: "
            f"median |difference| {np.median(off):.1f} deg, largest {max(off):.1f}"
        )
        if rolled:
            summary += f"; the roll's side right in {side_right} of {rolled}"
        print(summary)
        print(
            f"level-kinect roll against the sensor's roll: median |difference| "
            f"{np.median(level_off):.1f} deg, largest {max(level_off):.1f}"
        )


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    for source in sys.argv[1:]:
        if source.endswith(".npy"):
            print_lean(Path(source).stem, load(source))
        else:
            release_folder(Path(source))


if __name__ == "__main__":
    main()
