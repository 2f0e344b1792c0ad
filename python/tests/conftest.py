"""A small synthetic data folder made by the CLI (synth, ingest, train), shared by the tests.

The CLI binary is `$YOU2ME_BENCH_BIN`, else the workspace's release build."""

import json
import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def cli_binary() -> Path:
    b = Path(os.environ.get("YOU2ME_BENCH_BIN", ROOT / "target" / "release" / "you2me-bench"))
    if not b.is_file():
        raise FileNotFoundError(f"{b}: build it with `cargo build --release` (or set YOU2ME_BENCH_BIN)")
    return b


def run_cli(*args) -> subprocess.CompletedProcess:
    """Run the CLI; a failure shows its stderr."""
    p = subprocess.run([str(cli_binary()), *map(str, args)], capture_output=True, text=True)
    if p.returncode != 0:
        raise AssertionError(f"you2me-bench {' '.join(map(str, args))} failed:\n{p.stderr}")
    return p


@pytest.fixture(scope="session")
def data_dir(tmp_path_factory) -> Path:
    """Two sequences per activity and capture, 120 frames each (shorter ones can leave the
    Panoptic wearer ambiguous to ingest), and a You2Me model trained on
    the training half (2 epochs: its vocabulary is what the tests use)."""
    root = tmp_path_factory.mktemp("you2me")
    run_cli("synth", "--out", root / "release", "--sequences-per-activity", 2, "--frames", 120, "--seed", 7)
    run_cli("ingest", root / "release", "--out", root / "data")
    cfg = root / "ours.json"
    cfg.write_text(json.dumps({"preset": "small", "epochs": 2}))
    run_cli("train", "--data", root / "data", "--method", "ours", "--config", cfg)
    return root / "data"
