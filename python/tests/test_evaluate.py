"""`evaluate` against the CLI: the same predictions written as `r{N}.txt` files and scored by
`eval --method external` give the same `metrics.json` and `errors.parquet`, to the last digit."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

import you2me_bench as yb
from conftest import run_cli


def noisy_predictions(data, frame, seed):
    """A prediction per test sequence: the truth in `frame` plus noise, frame 3 not predicted."""
    rng = np.random.default_rng(seed)
    out = {}
    for seq in data.sequences("test"):
        if frame == "capture":
            truth = seq.wearer_released
            sigma = 0.05 if seq.capture == "kinect" else 5.0  # Kinect: normalised units; Panoptic: cm
        else:
            truth = seq.wearer_person_centric
            sigma = 0.15  # shoulder widths
        p = truth + rng.normal(0.0, sigma, truth.shape)
        p[2] = np.nan
        out[seq.name] = p
    return out


def write_prediction_files(predictions, data, root):
    """PRED_DIR/<capture>/<sequence>/r{N}.txt, every number as Python's shortest round-trip repr."""
    for name, poses in predictions.items():
        folder = root / data.sequence(name).capture / name
        folder.mkdir(parents=True)
        for n, pose in enumerate(poses, start=1):
            (folder / f"r{n}.txt").write_text(" ".join(repr(float(v)) for v in pose.ravel()))


@pytest.mark.parametrize("frame", ["capture", "person-centric"])
@pytest.mark.parametrize("protocol", ["you2me", "clean"])
def test_evaluate_equals_eval_external(data_dir, tmp_path, protocol, frame):
    data = yb.open_dataset(data_dir)
    predictions = noisy_predictions(data, frame, seed=len(protocol) + len(frame))
    write_prediction_files(predictions, data, tmp_path / "pred")
    run_cli("eval", "--data", data_dir, "--method", "external", "--predictions", tmp_path / "pred",
            "--prediction-frame", frame, "--protocol", protocol, "--bootstrap", 300,
            "--out", tmp_path / "results")
    cli = json.loads((tmp_path / "results" / "external" / "metrics.json").read_text())
    metrics, errors = yb.evaluate(predictions, data_dir, protocol=protocol, frame=frame,
                                  bootstrap=300, per_frame=True)
    assert metrics == cli
    assert set(metrics["captures"]) == {"kinect", "panoptic"}
    assert all(c["overall"]["frames"] > 0 for c in metrics["captures"].values())

    table = pq.read_table(tmp_path / "results" / "external" / "errors.parquet").to_pydict()
    assert len(table["error_cm"]) == sum(e.size for e in errors.values())
    for name, per_frame in errors.items():
        rows = [i for i, s in enumerate(table["sequence"]) if s == name]
        values = np.array([np.nan if table["error_cm"][i] is None else table["error_cm"][i] for i in rows])
        np.testing.assert_array_equal(per_frame.ravel(), values)
        assert [table["frame"][i] for i in rows[:: per_frame.shape[1]]] == list(range(1, per_frame.shape[0] + 1))
        assert np.isfinite(per_frame[0]).any()


def test_evaluate_defaults_are_evals(data_dir, tmp_path):
    """No arguments but the predictions: eval's defaults (you2me, capture, auto split, 2000
    resamples, seed 1), under a method name of the caller's choosing."""
    data = yb.open_dataset(data_dir)
    predictions = noisy_predictions(data, "capture", seed=3)
    write_prediction_files(predictions, data, tmp_path / "pred")
    run_cli("eval", "--data", data_dir, "--method", "external", "--predictions", tmp_path / "pred",
            "--out", tmp_path / "results")
    cli = json.loads((tmp_path / "results" / "external" / "metrics.json").read_text())
    assert yb.evaluate(predictions, data_dir) == cli
    renamed = yb.evaluate(predictions, data_dir, name="mine")
    assert renamed["method"] == "mine" and renamed["captures"] == cli["captures"]


def test_evaluate_rejects_what_eval_rejects(data_dir):
    data = yb.open_dataset(data_dir)
    good = noisy_predictions(data, "capture", seed=5)
    name = data.names("test", capture="kinect")[0]

    missing = {k: v for k, v in good.items() if k != name}
    with pytest.raises(yb.You2MeError, match=f"{name}.*no prediction"):
        yb.evaluate(missing, data_dir)

    short = dict(good, **{name: good[name][:-1]})
    with pytest.raises(yb.You2MeError, match=name):
        yb.evaluate(short, data_dir)

    longer = dict(good, **{name: np.concatenate([good[name], good[name][:1]])})
    with pytest.raises(yb.You2MeError, match=f"{name}.*frames"):
        yb.evaluate(longer, data_dir)

    joints = dict(good, **{name: good[name][:, :-1]})
    with pytest.raises(yb.You2MeError, match=f"{name}, frame 1: .*joints"):
        yb.evaluate(joints, data_dir)

    infinite = {k: v.copy() for k, v in good.items()}
    infinite[name][7, 0, 0] = np.inf
    with pytest.raises(yb.You2MeError, match=f"{name}, frame 8: .*infinite"):
        yb.evaluate(infinite, data_dir)

    typo = dict(good, convo99=good[name])
    with pytest.raises(yb.You2MeError, match="convo99.*no such sequence"):
        yb.evaluate(typo, data_dir)

    with pytest.raises(yb.You2MeError, match="protocol"):
        yb.evaluate(good, data_dir, protocol="official")
    with pytest.raises(ValueError, match="expected"):
        yb.evaluate({name: good[name][0]}, data_dir)
