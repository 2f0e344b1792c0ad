"""`torch.utils.data` over ingested sequences: windows of T frames with the paper's inputs and
targets. Importing this module needs torch; the rest of the package does not.

    from you2me_bench.torch import Windows
    train = Windows(data.sequences("train", capture="kinect"), window=16,
                    vocab="you2me-data/models/ours/kinect/vocab.json")
    loader = torch.utils.data.DataLoader(train, batch_size=8, shuffle=True)

Each item is a dict of tensors over `window` consecutive frames of one sequence:
`homography` (T, 135) and `openpose` (T, 50), the paper's camera-motion input and o_t, `scene`
(T, D) when the sequence has scene features, the target `pose` (T, J, 3) in the person-centric
frame, and with a vocabulary (a You2Me model folder's `<capture>/vocab.json`) the paper's
classification targets `label_<codebook>` (T,): the index of the nearest cluster centre over the
codebook's joints, -1 where the pose is not finite (use `ignore_index=-1`).
"""

from __future__ import annotations

import json
import os
from typing import Optional, Sequence as SequenceOf

import numpy as np

try:
    import torch
    from torch.utils.data import Dataset as _TorchDataset
except ImportError as e:  # pragma: no cover - depends on the environment
    raise ImportError("you2me_bench.torch needs PyTorch: pip install torch") from e

from .sequence import Sequence


def nearest_labels(poses: np.ndarray, joints: SequenceOf[int], centroids: np.ndarray) -> np.ndarray:
    """The index of the nearest centre (squared distance, the first of equals) of each pose's
    `joints`; -1 where those joints are not finite."""
    x = poses[:, list(joints), :].reshape(len(poses), -1)
    labels = np.full(len(poses), -1, dtype=np.int64)
    ok = np.isfinite(x).all(axis=1)
    if ok.any():
        d = ((x[ok, None, :] - centroids[None, :, :]) ** 2).sum(axis=2)
        labels[ok] = d.argmin(axis=1)
    return labels


class Windows(_TorchDataset):
    """Windows of `window` frames every `stride` frames (default: `window`, no overlap) over
    `sequences` of one capture; a sequence shorter than `window` gives none."""

    def __init__(
        self,
        sequences: SequenceOf[Sequence],
        window: int,
        stride: Optional[int] = None,
        vocab=None,
        dtype=torch.float32,
    ):
        if window < 1:
            raise ValueError(f"window {window}: at least 1 frame")
        stride = window if stride is None else stride
        if stride < 1:
            raise ValueError(f"stride {stride}: at least 1 frame")
        captures = {s.capture for s in sequences}
        if len(captures) > 1:
            raise ValueError(
                f"sequences of {sorted(captures)}: one capture per dataset (their skeletons differ)"
            )
        self.sequences = list(sequences)
        self.window = window
        self.dtype = dtype
        self.codebooks = _codebooks(vocab)
        self.index = [
            (i, start)
            for i, s in enumerate(self.sequences)
            for start in range(0, s.frames - window + 1, stride)
        ]
        self._labels = [
            {
                name: nearest_labels(s.wearer_person_centric, joints, centroids)
                for name, joints, centroids in self.codebooks
            }
            for s in self.sequences
        ]

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, k: int) -> dict:
        i, start = self.index[k]
        s = self.sequences[i]
        window = slice(start, start + self.window)
        item = {
            "homography": torch.as_tensor(s.homography[window], dtype=self.dtype),
            "openpose": torch.as_tensor(s.openpose[window], dtype=self.dtype),
            "pose": torch.as_tensor(s.wearer_person_centric[window], dtype=self.dtype),
        }
        if s.scene is not None:
            item["scene"] = torch.as_tensor(s.scene[window], dtype=self.dtype)
        for name, labels in self._labels[i].items():
            item[f"label_{name}"] = torch.as_tensor(labels[window])
        return item


def _codebooks(vocab) -> list:
    """`[(name, joints, centroids)]` of a vocabulary file (or its parsed JSON)."""
    if vocab is None:
        return []
    if isinstance(vocab, (str, os.PathLike)):
        with open(vocab, encoding="utf-8") as f:
            vocab = json.load(f)
    return [
        (c["name"], list(c["joints"]), np.asarray(c["centroids"], dtype=np.float64))
        for c in vocab["codebooks"]
    ]
