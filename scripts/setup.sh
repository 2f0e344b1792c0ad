#!/usr/bin/env bash
# Installs the system packages the build needs (OpenCV + libclang for the opencv crate)
# and the Python readers the tests use as independent checks; with `--tests`, also pdflatex,
# which the tests compile the report's LaTeX tables with, and the Python packages of the Python
# package's tests. Safe to run twice.
set -euo pipefail
export DEBIAN_FRONTEND=noninteractive
SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
have_libclang() { ls /usr/lib/llvm-*/lib/libclang.so >/dev/null 2>&1 || ls /usr/lib/llvm-*/lib/libclang-*.so* >/dev/null 2>&1; }
if ! pkg-config --exists opencv4 2>/dev/null || ! have_libclang || ! command -v rsvg-convert >/dev/null; then
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends libopencv-dev clang libclang-dev pkg-config librsvg2-bin >/dev/null
fi
if [ "${1:-}" = "--tests" ] && ! command -v pdflatex >/dev/null; then
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends texlive-latex-base texlive-latex-recommended >/dev/null
fi
if ! python3 -c "import mcap, pyarrow" 2>/dev/null; then
  python3 -m pip install -q mcap pyarrow numpy 2>/dev/null || python3 -m pip install -q --break-system-packages mcap pyarrow numpy || echo "warning: could not install the Python readers; external checks will say they are skipped"
fi
# pytest and PyTorch for the Python package's tests; websockets and the protobuf decoder of
# the mcap package for the viewer's (a Foxglove WebSocket client, schema checks)
PY_TESTS="pytest torch websockets mcap-protobuf-support protobuf"
if [ "${1:-}" = "--tests" ] && ! python3 -c "import pytest, torch, websockets, mcap_protobuf" 2>/dev/null; then
  python3 -m pip install -q $PY_TESTS 2>/dev/null || python3 -m pip install -q --break-system-packages $PY_TESTS
fi
# the test command checks formatting and lints too
if ! cargo fmt --version >/dev/null 2>&1 || ! cargo clippy --version >/dev/null 2>&1; then
  rustup component add rustfmt clippy 2>/dev/null || echo "warning: could not add rustfmt/clippy"
fi
