#!/usr/bin/env bash
# Sets up a fresh machine and runs every test (release profile: the model code trains
# 20x slower unoptimised, and one dependency build serves both the binary and the tests).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
cargo build --release --locked
# the outside checks (Python mcap, pyarrow, numpy) must run here, not be skipped
YOU2ME_BENCH_REQUIRE_PYTHON=1 cargo test --release --locked --workspace
