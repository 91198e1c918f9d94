#!/usr/bin/env bash
# Fresh-machine set-up: system OpenGL (Mesa EGL + llvmpipe), LLVM for Mitsuba's
# fast variant, a virtual environment with the package and its test extras.
set -euo pipefail
cd "$(dirname "$0")/.."
if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    missing=""
    # chromium: the viewer's browser tests (tests/test_viewer.py) drive it headless.
    for pkg in libegl1 libgl1 libgl1-mesa-dri libegl-mesa0 libllvm19 chromium; do
        dpkg -s "$pkg" >/dev/null 2>&1 || missing="$missing $pkg"
    done
    if [ -n "$missing" ]; then
        apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $missing >/dev/null \
            || echo "setup: could not install$missing (continuing)" >&2
    fi
fi
if [ ! -x .venv/bin/python ]; then
    python3.11 -m venv .venv 2>/dev/null || python3 -m venv .venv
fi
. .venv/bin/activate
python -m pip install -q --upgrade pip
python -m pip install -q -e '.[test,reference,viewer,cluster]'
