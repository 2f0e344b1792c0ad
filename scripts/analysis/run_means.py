#!/usr/bin/env python3
"""Each run's error in an experiment folder, as the mean over its trainings.

    python3 scripts/analysis/run_means.py EXPERIMENT_OUT [PROTOCOL]

EXPERIMENT_OUT is the `--out` of `you2me-bench experiment`; PROTOCOL is the one its file
names (`clean` unless given). For each data set, run and capture it prints the upper-body,
lower-body and all-joint error in cm, each the mean over the trainings of the overall number
in `results/<data>/t<k>/<run>/metrics.json`, and how many trainings that mean is over. The
claims' differences are in `summary.json`; this gives the levels they are differences of.
"""

import json
import sys
from pathlib import Path


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    root = Path(sys.argv[1]) / "results"
    protocol = sys.argv[2] if len(sys.argv) > 2 else "clean"
    if not root.is_dir():
        sys.exit(f"{root}: no results folder")
    print(f"{'data':12s} {'run':28s} {'capture':9s} {'upper':>6s} {'lower':>6s} {'all':>6s}  trainings")
    for data in sorted(p for p in root.iterdir() if p.is_dir()):
        levels = {}
        for metrics in sorted(data.glob("t*/*/metrics.json")):
            m = json.loads(metrics.read_text())
            if m["protocol"] != protocol:
                continue
            for capture, c in sorted(m["captures"].items()):
                if not c:
                    continue  # a capture the data set does not hold
                o = c["overall"]
                key = (metrics.parent.name, capture)
                levels.setdefault(key, []).append((o["upper_cm"], o["lower_cm"], o["all_cm"]))
        for (run, capture), rows in sorted(levels.items()):
            mean = [sum(r[i] for r in rows) / len(rows) for i in range(3)]
            print(
                f"{data.name:12s} {run:28s} {capture:9s} "
                f"{mean[0]:6.1f} {mean[1]:6.1f} {mean[2]:6.1f}  {len(rows)}"
            )


if __name__ == "__main__":
    main()
