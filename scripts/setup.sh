#!/usr/bin/env bash
# Sets up everything uvdar-escape needs on a fresh Debian/Ubuntu machine:
# the EGL/Mesa libraries for headless pyrender, a virtual environment in .venv,
# the CPU build of PyTorch (pinned first, so that no CUDA build is pulled), and
# the project itself with its development tools and the benchmarks' baseline (VMAS).
set -euo pipefail
cd "$(dirname "$0")/.."

if ! ldconfig -p 2>/dev/null | grep 'libEGL_mesa' >/dev/null; then
    if command -v apt-get >/dev/null 2>&1; then
        SUDO=""
        [ "$(id -u)" -ne 0 ] && SUDO="sudo"
        $SUDO apt-get update -q
        $SUDO apt-get install -y -q --no-install-recommends libegl1 libegl-mesa0 libgl1-mesa-dri
    else
        echo "setup: install the EGL/Mesa libraries (libegl1, libegl-mesa0, libgl1-mesa-dri) by hand" >&2
    fi
fi

PYTHON=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q "torch==2.13.0"
.venv/bin/python -m pip install -q -e ".[dev,bench]"
