#!/usr/bin/env bash
# Sets up a fresh machine and runs every test (release profile: the model code trains
# 20x slower unoptimised, and one dependency build serves both the binary and the tests).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh --tests
cargo fmt --all --check
cargo build --release --locked
# lints on every target, warnings as errors
cargo clippy --release --locked --workspace --all-targets -- -D warnings
# the outside checks (Python mcap, pyarrow, numpy; pdflatex) must run here, not be skipped
YOU2ME_BENCH_REQUIRE_PYTHON=1 YOU2ME_BENCH_REQUIRE_LATEX=1 cargo test --release --locked --workspace
# the Python package: the wheel built from this workspace (maturin, through pip), installed,
# and its pytest suite against the CLI built above (torch present: its test must run)
python3 -m pip install -q --root-user-action=ignore ./python
target="${CARGO_TARGET_DIR:-target}"
case "$target" in /*) ;; *) target="$PWD/$target" ;; esac
YOU2ME_BENCH_BIN="$target/release/you2me-bench" YOU2ME_BENCH_REQUIRE_TORCH=1 python3 -m pytest -q python/tests
