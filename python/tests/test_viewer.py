"""`eval --write-mcap`: every Foxglove message of a predictions file decodes against the schema
the file carries (the `foxglove` crate's), and the error topic is the per-frame mean of the
rows of `errors.parquet`."""

import json
import warnings

import numpy as np
import pyarrow.parquet as pq
from google.protobuf.unknown_fields import UnknownFieldSet
from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

import you2me_bench as yb
from conftest import run_cli


class JsonDecoder(McapDecoderFactory):
    def decoder_for(self, message_encoding, schema):
        return json.loads if message_encoding == "json" else None


def part_means(errors, joints):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a frame with no scored joint
        return np.nanmean(errors[:, joints], axis=1)


def test_predictions_files_decode_against_their_schemas(data_dir, tmp_path):
    out = tmp_path / "results"
    run_cli("eval", "--data", data_dir, "--method", "ours", "--protocol", "clean",
            "--bootstrap", 0, "--write-mcap", "--out", out)
    folder = out / "ours" / "predictions"
    files = sorted(folder.glob("*/*.mcap"))
    data = yb.open_dataset(data_dir)
    assert sorted(f.stem for f in files) == sorted(data.names("test"))
    table = pq.read_table(out / "ours" / "errors.parquet").to_pydict()
    for path in files:
        seq = data.sequence(path.stem)
        seen = {}
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory(), JsonDecoder()])
            for schema, channel, message, decoded in reader.iter_decoded_messages():
                seen.setdefault(channel.topic, []).append((message.log_time, decoded))
                if channel.message_encoding == "protobuf":
                    assert schema.name.startswith("foxglove.") and schema.encoding == "protobuf"
                    assert len(UnknownFieldSet(decoded)) == 0, channel.topic
                    assert decoded.ByteSize() == len(message.data)
        assert set(seen) == {"/skeletons", "/camera/image", "/error/clean"}
        assert all(len(v) == seq.frames for v in seen.values())
        times = [t for t, _ in seen["/skeletons"]]
        np.testing.assert_array_equal(np.array(times, dtype=np.uint64), seq.timestamps_ns)
        update = seen["/skeletons"][0][1]
        assert [e.id for e in update.entities] == ["truth", "prediction"]
        truth = update.entities[0]
        joints = seq.wearer_released.shape[1]
        assert len(truth.spheres) == np.isfinite(seq.wearer_person_centric[0]).all(axis=1).sum() == joints
        centre = truth.spheres[0].pose.position
        np.testing.assert_allclose([centre.x, centre.y, centre.z],
                                   seq.wearer_person_centric[0, 0] * 0.35, rtol=1e-12)
        for (_, image), jpeg in zip(seen["/camera/image"][:3], seq.images([1, 2, 3])):
            assert image.format == "jpeg" and image.data == jpeg
        rows = [i for i, s in enumerate(table["sequence"]) if s == path.stem]  # frame-major
        errors = np.array([np.nan if table["error_cm"][i] is None else table["error_cm"][i]
                           for i in rows]).reshape(seq.frames, joints)
        upper = np.array([table["part"][i] == "upper" for i in rows[:joints]])
        got = [m for _, m in seen["/error/clean"]]
        assert [g["frame"] for g in got] == list(range(1, seq.frames + 1))
        for key, mask in (("upper_cm", upper), ("lower_cm", ~upper), ("all_cm", np.ones(joints, bool))):
            want = part_means(errors, np.flatnonzero(mask))
            have = np.array([np.nan if g[key] is None else g[key] for g in got])
            np.testing.assert_allclose(have, want, rtol=1e-12, equal_nan=True)


def test_view_serves_the_sequence_and_its_predictions(data_dir, tmp_path):
    """A Foxglove WebSocket client (protocol `foxglove.sdk.v1`) gets the advertised channels of
    both files and, subscribed, skeletons that decode against the advertised schema."""
    import base64
    import re
    import subprocess

    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
    from websockets.sync.client import connect

    from conftest import cli_binary

    out = tmp_path / "results"
    run_cli("eval", "--data", data_dir, "--method", "ours", "--bootstrap", 0, "--write-mcap",
            "--out", out)
    name = yb.open_dataset(data_dir).names("test", capture="kinect")[0]
    prediction = out / "ours" / "predictions" / "kinect" / f"{name}.mcap"
    sequence = data_dir / "kinect" / f"{name}.mcap"
    server = subprocess.Popen(
        [str(cli_binary()), "view", str(sequence), "--prediction", str(prediction), "--port", "0",
         "--speed", "4"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        line = server.stdout.readline()
        address = re.search(r"ws://127\.0\.0\.1:\d+", line)
        assert address, line
        with connect(address.group(0), subprotocols=["foxglove.sdk.v1"], open_timeout=10) as ws:
            channels = {}
            while "/skeletons" not in channels or "/wearer/pose_released" not in channels:
                msg = json.loads(ws.recv(timeout=10))
                if msg["op"] == "advertise":
                    channels.update({c["topic"]: c for c in msg["channels"]})
            # the sequence's own camera topic wins over the predictions file's
            assert channels["/camera/image"]["schemaEncoding"] == "jsonschema"
            skeletons = channels["/skeletons"]
            assert skeletons["encoding"] == "protobuf" and skeletons["schemaName"] == "foxglove.SceneUpdate"
            ws.send(json.dumps({"op": "subscribe",
                                "subscriptions": [{"id": 7, "channelId": skeletons["id"]}]}))
            while True:
                data = ws.recv(timeout=10)
                if isinstance(data, bytes) and data[0] == 0x01:
                    break
            assert int.from_bytes(data[1:5], "little") == 7
            fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(skeletons["schema"]))
            pool = descriptor_pool.DescriptorPool()
            for f in fds.file:
                pool.Add(f)
            update_class = message_factory.GetMessageClass(pool.FindMessageTypeByName("foxglove.SceneUpdate"))
            update = update_class.FromString(data[13:])
            assert [e.id for e in update.entities] == ["truth", "prediction"]
            assert len(UnknownFieldSet(update)) == 0
    finally:
        server.kill()
        server.wait()
    assert "/camera/image" in server.stderr.read()
