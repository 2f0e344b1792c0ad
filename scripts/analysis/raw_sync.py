#!/usr/bin/env python3
"""How well `ingest --raw` aligns the synthetic raw recordings' clocks.

    python3 scripts/analysis/raw_sync.py RELEASE DATA

RELEASE is a `synth --unprocessed` folder (its `synth.json` holds each sequence's true
mocap clock offset), DATA the folder `ingest RELEASE --raw --keep-going --no-images` wrote.
For every synthetic sequence it prints the estimated offset's error in video frames, or that
the sequence was refused (listed under `failed` in the manifest), then per capture how many
land within one frame, how many were refused, and how many were accepted more than one frame
off (the real failure: a refusal asks for `--offset`, a wrong estimate does not). Needs
the `you2me_bench` package (`pip install ./python`).
"""

import json
import sys
from pathlib import Path

import you2me_bench as yb

# every synthetic chest video runs at 30 frames/s (SynthConfig::frames)
VIDEO_FPS = 30.0


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    release, data = Path(sys.argv[1]), Path(sys.argv[2])
    truth = json.loads((release / "synth.json").read_text())
    manifest = json.loads((data / "manifest.json").read_text())
    refused = {(f["capture"], f["sequence"]) for f in manifest.get("failed", [])}
    # per capture: the error in frames of each accepted clip, None for a refused one
    errors = {}
    for seq in truth["sequences"]:
        capture, name = seq["capture"], seq["name"]
        clips = errors.setdefault(capture, [])
        mcap_path = data / capture / f"{name}.mcap"
        if (capture, name) in refused or not mcap_path.is_file():
            clips.append(None)
            print(f"{capture}/{name}: refused")
            continue
        sync = yb.open(str(mcap_path)).meta.get("sync")
        if sync is None or sync.get("method") != "estimated":
            sys.exit(f"{mcap_path}: no estimated `sync` in its metadata (was it ingested with --raw?)")
        err = abs(sync["offset_s"] - seq["mocap_clock"]["offset_s"]) * VIDEO_FPS
        clips.append(err)
        print(f"{capture}/{name}: {err:.3f} frames off (confidence {sync['confidence']:.3f})")
    for capture, clips in sorted(errors.items()):
        accepted = [e for e in clips if e is not None]
        within = sum(e < 1.0 for e in accepted)
        worst = max(accepted, default=float("nan"))
        print(
            f"{capture}: {within} of {len(clips)} within one frame, "
            f"{len(clips) - len(accepted)} refused, {len(accepted) - within} accepted more "
            f"than one frame off; worst accepted {worst:.2f} frames"
        )


if __name__ == "__main__":
    main()
