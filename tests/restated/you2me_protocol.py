"""An independent restatement of the `you2me` protocol, for the end-to-end tests.

It reads the release tree itself (Kinect `p{N}.txt`, Panoptic `body3DScene_{N}.json`), not
the project's MCAP files, and follows official-protocol.md step by step with numpy:
`trans_pose.m` (Kinect), its documented Panoptic analogue (half a turn about x first), and
`calc_error.m`'s sums and divisors. Nothing here is shared with the Rust code.

    python3 you2me_protocol.py predict RELEASE MANIFEST OUT --kind noisy|wrong --seed S
    python3 you2me_protocol.py score RELEASE MANIFEST PRED   -> JSON {capture: {seq: {...}}}
"""
import json
import math
import os
import sys

import numpy as np

KINECT = dict(
    joints=25, sr=8, sl=4, centre=lambda p: p[1], tips=(21, 23),
    upper=[1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 20, 21, 22, 23, 24], lower=[0, 12, 13, 14, 15, 16, 17, 18, 19],
    div=(25.0, 15.0, 9.0), upright=np.array([1.0, 1.0, 1.0]),
)
PANOPTIC = dict(
    joints=19, sr=9, sl=3, centre=lambda p: (p[0] + p[2]) / 2.0, tips=(5, 11),
    upper=[0, 1, 3, 4, 5, 9, 10, 11, 15, 16, 17, 18], lower=[2, 6, 7, 8, 12, 13, 14],
    div=(19.0, 12.0, 7.0), upright=np.array([1.0, -1.0, -1.0]),  # half a turn about x
)


def rot_y(a):
    return np.array([[math.cos(a), 0.0, math.sin(a)], [0.0, 1.0, 0.0], [-math.sin(a), 0.0, math.cos(a)]])


def trans_pose(lay, pose):
    p = pose * lay["upright"]
    p = p - p[lay["sr"]]
    u = p[lay["sl"]].copy()
    u[1] = 0.0
    u = u / np.linalg.norm(u)
    p = p @ rot_y(-math.acos(max(-1.0, min(1.0, float(u @ np.array([0.0, 0.0, 1.0])))))).T
    p = p - lay["centre"](p)
    tl, tr = lay["tips"]
    if p[tl, 0] > 0 and p[tr, 0] > 0:
        p = p @ rot_y(3.14159).T
        p = p - lay["centre"](p)
    return p


def calc_error(lay, gts, preds):
    n = len(gts)
    totals = np.zeros(lay["joints"])
    frame_sum, nan_frames = 0.0, 0
    for g, q in zip(gts, preds):
        d = np.linalg.norm(trans_pose(lay, g) - trans_pose(lay, q), axis=1)
        totals += d
        s = d.sum()
        if math.isnan(s):
            nan_frames += 1
        else:
            frame_sum += s
    last = preds[-1]
    r = 30.0 / np.linalg.norm(last[lay["sr"]] - last[lay["sl"]])
    da, du, dl = lay["div"]
    return {
        "all": frame_sum / (n - nan_frames) * r / da,
        "upper": totals[lay["upper"]].sum() * r / du / n,
        "lower": totals[lay["lower"]].sum() * r / dl / n,
        "frames": n,
    }


def ground_truth(release, entry):
    """The wearer's released poses of one manifest entry, read from the release tree."""
    name = entry.get("release_name") or entry["sequence"]
    if entry["capture"] == "kinect":
        d = os.path.join(release, "kinect", name, "synchronized", "gt-egopose")
        return [np.loadtxt(os.path.join(d, f"p{i}.txt")).reshape(25, 3) for i in range(1, entry["frames"] + 1)]
    wearer = entry["wearer"]["body_id"]
    d = os.path.join(release, "cmu", name, "synchronized", "gt-skeletons")
    out = []
    for i in range(1, entry["frames"] + 1):
        with open(os.path.join(d, f"body3DScene_{i}.json")) as f:
            bodies = json.load(f)["bodies"]
        (body,) = [b for b in bodies if b["id"] == wearer]
        out.append(np.array(body["joints19"], dtype=float).reshape(19, 4)[:, :3])
    return out


def entries(manifest):
    with open(manifest) as f:
        return json.load(f)["sequences"]


def predict(release, manifest, out, kind, seed):
    rng = np.random.default_rng(seed)
    for e in entries(manifest):
        gts = ground_truth(release, e)
        unit = 0.1 / 30.0 if e["capture"] == "kinect" else 1.0  # released units per cm
        if kind == "noisy":
            preds = [g + rng.normal(0.0, 2.0 * unit, g.shape) for g in gts]
        else:  # wrong: the sequence backwards, turned a quarter about the vertical, shifted
            preds = [g @ rot_y(1.5707963).T + 50.0 * unit for g in reversed(gts)]
        d = os.path.join(out, e["capture"], e["sequence"])
        os.makedirs(d, exist_ok=True)
        for i, p in enumerate(preds, start=1):
            with open(os.path.join(d, f"r{i}.txt"), "w") as f:
                f.write(",".join(repr(float(v)) for v in p.reshape(-1)) + "\n")


def score(release, manifest, pred):
    res = {}
    for e in entries(manifest):
        lay = KINECT if e["capture"] == "kinect" else PANOPTIC
        gts = ground_truth(release, e)
        d = os.path.join(pred, e["capture"], e["sequence"])
        preds = [np.loadtxt(os.path.join(d, f"r{i}.txt"), delimiter=",").reshape(-1, 3) for i in range(1, len(gts) + 1)]
        res.setdefault(e["capture"], {})[e["sequence"]] = calc_error(lay, gts, preds)
    json.dump(res, sys.stdout)


if __name__ == "__main__":
    cmd, release, manifest, third = sys.argv[1:5]
    if cmd == "predict":
        kind = sys.argv[sys.argv.index("--kind") + 1]
        seed = int(sys.argv[sys.argv.index("--seed") + 1])
        predict(release, manifest, third, kind, seed)
    else:
        score(release, manifest, third)
