#!/usr/bin/env python3
"""How well `ingest --raw` aligns the synthetic raw recordings' clocks.

    python3 scripts/analysis/raw_sync.py RELEASE DATA

RELEASE is a `synth --unprocessed` folder (its `synth.json` holds each sequence's true
mocap clock offset), DATA the folder `ingest RELEASE --raw --keep-going --no-images` wrote.
For every synthetic sequence it prints the estimated offset's error in video frames, or that
the sequence was refused (listed under `failed` in the manifest), then per capture how many
land within one frame, how many were refused, and how many were accepted more than one frame
off (the real failure: a refusal asks for `--offset`, a wrong estimate does not). Reads the
MCAP metadata with the Python `mcap` package, independently of the Rust reader.
"""

import json
import sys
from pathlib import Path

from mcap.reader import make_reader

# every synthetic chest video runs at 30 frames/s (SynthConfig::frames)
VIDEO_FPS = 30.0


def sync_of(mcap_path):
    with open(mcap_path, "rb") as f:
        for record in make_reader(f).iter_metadata():
            if record.name == "you2me.sequence":
                return json.loads(record.metadata["json"]).get("sync")
    return None


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    release, data = Path(sys.argv[1]), Path(sys.argv[2])
    truth = json.loads((release / "synth.json").read_text())
    manifest = json.loads((data / "manifest.json").read_text())
    refused = {(f["capture"], f["sequence"]) for f in manifest.get("failed", [])}
    tally = {}
    for seq in truth["sequences"]:
        capture, name = seq["capture"], seq["name"]
        t = tally.setdefault(capture, {"clips": 0, "within": 0, "refused": 0, "wrong": 0, "errors": []})
        t["clips"] += 1
        mcap_path = data / capture / f"{name}.mcap"
        if (capture, name) in refused or not mcap_path.is_file():
            t["refused"] += 1
            print(f"{capture}/{name}: refused")
            continue
        sync = sync_of(mcap_path)
        if sync is None or sync.get("method") != "estimated":
            sys.exit(f"{mcap_path}: no estimated `sync` in its metadata (was it ingested with --raw?)")
        err = abs(sync["offset_s"] - seq["mocap_clock"]["offset_s"]) * VIDEO_FPS
        t["errors"].append(err)
        if err < 1.0:
            t["within"] += 1
        else:
            t["wrong"] += 1
        print(f"{capture}/{name}: {err:.3f} frames off (confidence {sync['confidence']:.3f})")
    for capture, t in sorted(tally.items()):
        worst = max(t["errors"], default=float("nan"))
        print(
            f"{capture}: {t['within']} of {t['clips']} within one frame, {t['refused']} refused, "
            f"{t['wrong']} accepted more than one frame off; worst accepted {worst:.2f} frames"
        )


if __name__ == "__main__":
    main()
