#!/usr/bin/env bash
# Sets up a fresh machine, builds, and runs the demo on the embedded synthetic default.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
cargo build --release --locked
./target/release/you2me-bench demo "$@"
