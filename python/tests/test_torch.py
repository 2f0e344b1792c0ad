"""The torch adapter: windows with the paper's inputs and targets, and one training step of a
small LSTM classifier on them. Needs torch (installed by scripts/test.sh)."""

import json
import os

import numpy as np
import pytest

import you2me_bench as yb

if os.environ.get("YOU2ME_BENCH_REQUIRE_TORCH"):
    import torch  # the test command installs it: a missing torch is a failure there
else:
    torch = pytest.importorskip("torch", reason="torch is not installed")
from you2me_bench.torch import Windows, nearest_labels  # noqa: E402


@pytest.fixture(scope="module")
def kinect_train(data_dir):
    return yb.open_dataset(data_dir).sequences("train", capture="kinect")


def test_windows_hold_the_sequences_frames(kinect_train, data_dir):
    vocab = data_dir / "models" / "ours" / "kinect" / "vocab.json"
    ds = Windows(kinect_train, window=16, stride=8, vocab=vocab)
    per_sequence = [(s.frames - 16) // 8 + 1 for s in kinect_train]
    assert len(ds) == sum(per_sequence)
    item = ds[per_sequence[0] + 1]  # the second window of the second sequence
    seq = kinect_train[1]
    np.testing.assert_array_equal(item["homography"].numpy(), seq.homography[8:24].astype(np.float32))
    np.testing.assert_array_equal(item["openpose"].numpy(), seq.openpose[8:24].astype(np.float32))
    np.testing.assert_array_equal(item["pose"].numpy(), seq.wearer_person_centric[8:24].astype(np.float32))
    assert item["pose"].shape == (16, 25, 3)
    names = [c["name"] for c in json.loads(vocab.read_text())["codebooks"]]
    assert names == ["upper", "lower"]
    for name in names:
        labels = item[f"label_{name}"]
        assert labels.dtype == torch.int64 and labels.shape == (16,)
        assert ((labels >= 0) & (labels < 2000)).all()


def test_labels_are_the_nearest_centre(data_dir):
    book = json.loads((data_dir / "models" / "ours" / "kinect" / "vocab.json").read_text())["codebooks"][0]
    centroids = np.asarray(book["centroids"])
    joints = book["joints"]
    poses = np.full((len(centroids), 25, 3), np.nan)
    poses[:, joints, :] = centroids.reshape(len(centroids), len(joints), 3)
    np.testing.assert_array_equal(nearest_labels(poses, joints, centroids), np.arange(len(centroids)))
    poses[0, joints[0], 0] = np.nan
    assert nearest_labels(poses, joints, centroids)[0] == -1


def test_one_training_step_changes_the_network(kinect_train, data_dir):
    torch.manual_seed(0)
    vocab = data_dir / "models" / "ours" / "kinect" / "vocab.json"
    ds = Windows(kinect_train, window=16, vocab=vocab)
    k = len(json.loads(vocab.read_text())["codebooks"][0]["centroids"])
    batch = next(iter(torch.utils.data.DataLoader(ds, batch_size=4, shuffle=True)))
    inputs = torch.cat([batch["homography"], batch["openpose"]], dim=2)
    lstm = torch.nn.LSTM(inputs.shape[2], 32, batch_first=True)
    head = torch.nn.Linear(32, k)
    params = list(lstm.parameters()) + list(head.parameters())
    before = [p.detach().clone() for p in params]
    opt = torch.optim.Adam(params, lr=1e-3)
    out, _ = lstm(inputs)
    loss = torch.nn.functional.cross_entropy(
        head(out).reshape(-1, k), batch["label_upper"].reshape(-1), ignore_index=-1
    )
    opt.zero_grad()
    loss.backward()
    opt.step()
    assert torch.isfinite(loss)
    assert all(not torch.equal(b, p) for b, p in zip(before, params))
