#!/usr/bin/env bash
# Installs the system packages the build needs (OpenCV + libclang for the opencv crate)
# and the Python readers the tests use as independent checks. Safe to run twice.
set -euo pipefail
export DEBIAN_FRONTEND=noninteractive
SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
if ! pkg-config --exists opencv4 2>/dev/null || [ ! -e /usr/lib/llvm-14/lib/libclang.so ] && ! ls /usr/lib/llvm-*/lib/libclang.so >/dev/null 2>&1; then
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends libopencv-dev clang libclang-dev pkg-config librsvg2-bin >/dev/null
fi
if ! python3 -c "import mcap, pyarrow" 2>/dev/null; then
  python3 -m pip install -q mcap pyarrow numpy 2>/dev/null || python3 -m pip install -q --break-system-packages mcap pyarrow numpy || echo "warning: could not install the Python readers; external checks will say they are skipped"
fi
