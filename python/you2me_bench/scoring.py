"""Scoring predictions held in memory, exactly as `you2me-bench eval --method external`."""

from __future__ import annotations

import json
import os
from typing import Mapping, Optional, Sequence as SequenceOf

import numpy as np

from . import _native


def evaluate(
    predictions: Mapping[str, np.ndarray],
    data_dir,
    protocol: str = "you2me",
    frame: str = "capture",
    split: str = "auto",
    sequences: Optional[SequenceOf[str]] = None,
    bootstrap: int = 2000,
    seed: int = 1,
    name: Optional[str] = None,
    per_frame: bool = False,
):
    """Score `{sequence: (frames, joints, 3) array}` against the data folder `data_dir`.

    The arguments are `eval`'s, with its defaults: `protocol` `you2me` (the original script) or
    `clean`; `frame` the predictions' coordinates, `capture` (the capture's released
    convention, what the original sample.py writes) or `person-centric` (the frame and units of
    `Sequence.wearer_person_centric`); the test sequences of `split`, or `sequences`. Every
    scored sequence needs a prediction with its frame count and joint count; NaN marks a frame
    not predicted. Returns `metrics.json` as a dict (`name` replaces `external` as the method's
    name), and with `per_frame` also `{sequence: (frames, joints) errors in cm}` (NaN where the
    protocol excludes the value), the rows of `errors.parquet`.
    """
    arrays = {}
    for seq, a in predictions.items():
        a = np.ascontiguousarray(a, dtype=np.float64)
        if a.ndim != 3:
            raise ValueError(f"predictions[{seq!r}]: shape {a.shape}, expected (frames, joints, 3)")
        arrays[str(seq)] = a
    metrics_json, errors = _native.evaluate(
        arrays,
        os.fspath(data_dir),
        protocol,
        frame,
        split,
        None if sequences is None else [str(s) for s in sequences],
        int(bootstrap),
        int(seed),
        name,
        bool(per_frame),
    )
    metrics = json.loads(metrics_json)
    return (metrics, errors) if per_frame else metrics
