"""`open` and `open_dataset` against independent readers: the Python `mcap` package on the same
file, and the CLI's `inspect --json`."""

import base64
import json

import numpy as np
import pytest
from mcap.reader import make_reader

import you2me_bench as yb
from conftest import run_cli


def raw_messages(path):
    """topic -> [(log_time, decoded JSON)] in file order, read by the `mcap` package."""
    out = {}
    with open(path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages():
            body = json.loads(message.data) if channel.message_encoding == "json" else message.data
            out.setdefault(channel.topic, []).append((message.log_time, body))
    return out


def nullable(values):
    return np.array([np.nan if v is None else v for v in values], dtype=np.float64)


@pytest.fixture(scope="module", params=["kinect/convo43.mcap", "panoptic/3-convo1.mcap"])
def sequence_file(request, data_dir):
    return data_dir / request.param


def test_arrays_equal_the_messages_of_the_file(sequence_file):
    seq = yb.open(sequence_file)
    raw = raw_messages(sequence_file)
    joints = seq.wearer_released.shape[1]
    topics = {
        "/wearer/pose_released": seq.wearer_released,
        "/wearer/pose_person_centric": seq.wearer_person_centric,
        "/interactee/pose_released": seq.interactee_released,
    }
    for topic, array in topics.items():
        msgs = raw[topic]
        assert array.shape[0] == len(msgs) == seq.frames
        expected = np.stack([nullable(m["positions"]).reshape(-1, 3) for _, m in msgs])
        np.testing.assert_array_equal(array, expected, err_msg=topic)
        assert [m["frame"] for _, m in msgs] == list(range(1, seq.frames + 1))
    assert seq.wearer_released.shape == (seq.frames, joints, 3)
    homography = np.stack([nullable(m["values"]) for _, m in raw["/camera/homography"]])
    np.testing.assert_array_equal(seq.homography, homography)
    keypoints = raw["/interactee/keypoints_2d"]
    np.testing.assert_array_equal(
        seq.keypoints, np.stack([np.array(m["keypoints"]).reshape(25, 3) for _, m in keypoints])
    )
    # o_t: x / width and y / height of the detected keypoints, 0 for the others
    _, first = keypoints[0]
    k = np.array(first["keypoints"]).reshape(25, 3)
    scale = np.array([first["image_width"], first["image_height"]], dtype=np.float64)
    o_t = np.where(k[:, 2:3] > 0, k[:, :2] / scale, 0.0).ravel()
    np.testing.assert_array_equal(seq.openpose[0], o_t)
    times = [t for t, _ in raw["/wearer/pose_released"]]
    np.testing.assert_array_equal(seq.timestamps_ns, np.array(times, dtype=np.uint64))
    if seq.capture == "panoptic":
        conf = np.stack([np.array(m["confidence"]) for _, m in raw["/wearer/pose_released"]])
        np.testing.assert_array_equal(seq.wearer_confidence, conf)
    else:
        assert seq.wearer_confidence is None


def test_body_frames_map_person_centric_to_released(sequence_file):
    seq = yb.open(sequence_file)
    back = seq.body_frame_origin[:, None, :] + seq.body_frame_scale[:, None, None] * (
        seq.wearer_person_centric @ seq.body_frame_axes
    )
    scale = np.nanmax(np.abs(seq.wearer_released))
    np.testing.assert_allclose(back, seq.wearer_released, atol=1e-12 * scale, rtol=0)


def test_images_are_the_files_jpeg_bytes(sequence_file):
    seq = yb.open(sequence_file)
    images = raw_messages(sequence_file)["/camera/image"]
    assert len(images) == seq.frames
    wanted = [seq.frames, 1, 5, 5]
    got = seq.images(wanted)
    for frame, jpeg in zip(wanted, got):
        assert jpeg == base64.b64decode(images[frame - 1][1]["data"])
        assert jpeg[:3] == b"\xff\xd8\xff"
    assert seq.image(2) == base64.b64decode(images[1][1]["data"])
    with pytest.raises(yb.You2MeError, match="frame 0"):
        seq.image(0)


def test_metadata_equals_inspect_json(sequence_file):
    seq = yb.open(sequence_file)
    inspected = json.loads(run_cli("inspect", sequence_file, "--json").stdout)
    assert seq.meta == inspected["meta"]
    assert inspected["start_ns"] == int(seq.timestamps_ns[0])
    assert inspected["end_ns"] == int(seq.timestamps_ns[-1])
    counts = {c["topic"]: c["messages"] for c in inspected["channels"]}
    assert counts["/wearer/pose_released"] == counts["/camera/image"] == seq.frames
    assert seq.name == inspected["meta"]["sequence"]
    assert seq.capture in ("kinect", "panoptic") and seq.activity == "conversation"


def test_dataset_roles_are_the_split_eval_scores(data_dir):
    data = yb.open_dataset(data_dir)
    manifest = json.loads((data_dir / "manifest.json").read_text())
    assert [e["sequence"] for e in data.entries] == [e["sequence"] for e in manifest["sequences"]]
    out = data_dir.parent / "ours-results"
    run_cli("eval", "--data", data_dir, "--method", "ours", "--bootstrap", 0, "--out", out)
    metrics = json.loads((out / "ours" / "metrics.json").read_text())
    scored = {s for c in metrics["captures"].values() for s in c.get("per_sequence", {})}
    assert set(data.names("test")) == scored
    assert set(data.names("train")).isdisjoint(scored)
    assert metrics["provenance"]["split"] == data.split
    seq = data.sequence(data.names("test", capture="panoptic")[0])
    assert seq.split == "test" and seq.capture == "panoptic"
    assert yb.open(seq.path).split == "test"
    assert seq.wearer["rule"]


def test_bad_input_raises_the_rust_message(tmp_path, data_dir):
    with pytest.raises(yb.You2MeError, match="no-such.mcap"):
        yb.open(tmp_path / "no-such.mcap")
    broken = tmp_path / "broken.mcap"
    broken.write_bytes((data_dir / "kinect" / "convo43.mcap").read_bytes()[:5000])
    with pytest.raises(yb.You2MeError, match="broken.mcap"):
        yb.open(broken)
    with pytest.raises(yb.You2MeError, match="manifest"):
        yb.open_dataset(tmp_path)
