"""Ingested sequences (one MCAP file each) and data folders (a manifest of them)."""

from __future__ import annotations

import builtins
import json
import os
from dataclasses import dataclass, field
from typing import Iterator, Optional, Sequence as SequenceOf

import numpy as np

from . import _native

# The wearer's pose in each convention the file carries (docs/FORMAT.md, ARCHITECTURE.md
# "Coordinates"): as released, and the paper's person-centric frame.
POSE_CONVENTIONS = ("released", "person_centric")


@dataclass(frozen=True)
class Sequence:
    """One ingested sequence: every per-frame array of its MCAP file, frame-major.

    Poses are float64 `(frames, joints, 3)` in C order, NaN where the file has no number.
    `openpose` is the paper's o_t (50 numbers: x / width, y / height, 0 when undetected);
    `keypoints` the 25 OpenPose BODY_25 detections in pixels `(x, y, confidence)`.
    `body_frame_*` map person-centric to released coordinates per frame:
    `released = origin + scale * (pc @ axes)`. JPEG frames are read on demand (`image`).
    """

    path: str
    meta: dict
    wearer_released: np.ndarray
    wearer_person_centric: np.ndarray
    wearer_confidence: Optional[np.ndarray]
    interactee_released: Optional[np.ndarray]
    body_frame_origin: np.ndarray
    body_frame_axes: np.ndarray
    body_frame_scale: np.ndarray
    keypoints: np.ndarray
    openpose: np.ndarray
    openpose_people: np.ndarray
    homography: np.ndarray
    scene: Optional[np.ndarray]
    timestamps_ns: np.ndarray
    split: Optional[str] = field(default=None)

    @property
    def name(self) -> str:
        return self.meta["sequence"]

    @property
    def capture(self) -> str:
        return self.meta["capture"]

    @property
    def activity(self) -> str:
        return self.meta["activity"]

    @property
    def wearer(self) -> Optional[dict]:
        """How the Panoptic camera wearer was chosen (None for Kinect)."""
        return self.meta.get("wearer")

    @property
    def frames(self) -> int:
        return int(self.wearer_released.shape[0])

    def __len__(self) -> int:
        return self.frames

    def wearer_pose(self, convention: str = "person_centric") -> np.ndarray:
        """The wearer's poses in `convention`, one of `POSE_CONVENTIONS`."""
        if convention == "released":
            return self.wearer_released
        if convention == "person_centric":
            return self.wearer_person_centric
        raise ValueError(f"convention {convention!r}: one of {', '.join(POSE_CONVENTIONS)}")

    def image(self, frame: int) -> bytes:
        """The JPEG bytes of `frame` (1-based, as `imxx{N}.jpg`)."""
        return self.images([frame])[0]

    def images(self, frames: Optional[SequenceOf[int]] = None) -> list:
        """The JPEG bytes of `frames` (1-based; default all), read in one pass over the file."""
        wanted = builtins.list(range(1, self.frames + 1)) if frames is None else builtins.list(frames)
        return _native.read_images(self.path, wanted)


def _sequence(path: str, split: Optional[str] = None) -> Sequence:
    raw = _native.read_sequence(os.fspath(path))
    meta = json.loads(raw.pop("meta_json"))
    return Sequence(path=os.fspath(path), meta=meta, split=split, **raw)


def open(path) -> Sequence:  # noqa: A001 - the package's verb, as in you2me_bench.open
    """Read one ingested sequence file. Its `split` is the default split's role of the sequence
    when the file sits in a data folder (`DATA/<capture>/<name>.mcap` beside `manifest.json`)."""
    path = os.fspath(path)
    data_dir = os.path.dirname(os.path.dirname(os.path.abspath(path)))
    split = None
    if os.path.isfile(os.path.join(data_dir, "manifest.json")):
        dataset = open_dataset(data_dir)
        for entry, role in zip(dataset.entries, dataset.roles):
            if os.path.samefile(os.path.join(data_dir, entry["file"]), path):
                split = role
                break
    return _sequence(path, split)


@dataclass(frozen=True)
class Dataset:
    """A data folder: its manifest's sequences in manifest order, each with its role
    (`train`, `test`, `both` or None) under `split`, resolved as `train` and `eval` do."""

    root: str
    split: str
    entries: list
    roles: list

    def __len__(self) -> int:
        return len(self.entries)

    def __iter__(self) -> Iterator[Sequence]:
        for i in range(len(self.entries)):
            yield self[i]

    def __getitem__(self, i: int) -> Sequence:
        e = self.entries[i]
        return _sequence(os.path.join(self.root, e["file"]), self.roles[i])

    def names(self, role: Optional[str] = None, capture: Optional[str] = None) -> list:
        """Sequence names, those of one role (`train` also takes `both`) and capture."""
        out = []
        for e, r in zip(self.entries, self.roles):
            if capture is not None and e["capture"] != capture:
                continue
            if role is not None and not (r == role or (r == "both" and role in ("train", "test"))):
                continue
            out.append(e["sequence"])
        return out

    def sequence(self, name: str) -> Sequence:
        for i, e in enumerate(self.entries):
            if e["sequence"] == name:
                return self[i]
        raise KeyError(f"{name}: not in {os.path.join(self.root, 'manifest.json')}")

    def sequences(self, role: Optional[str] = None, capture: Optional[str] = None) -> list:
        """The loaded sequences of `names(role, capture)`."""
        return [self.sequence(n) for n in self.names(role, capture)]


def open_dataset(data_dir, split: str = "auto") -> Dataset:
    """A data folder written by `you2me-bench ingest` (its `manifest.json`)."""
    root = os.fspath(data_dir)
    manifest_json, label, roles = _native.read_dataset(root, split)
    manifest = json.loads(manifest_json)
    return Dataset(root=root, split=label, entries=manifest["sequences"], roles=builtins.list(roles))
