#!/usr/bin/env bash
# Create .venv (if missing) and install the project with its RL, Ray, rl_zoo3 and dev extras.
# torch is pinned to 2.13.0 and installed first: that is the CPU build on disk; an
# unpinned torch would pull a multi-GB CUDA build. SUMO comes from PyPI wheels.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PYTHON" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet torch==2.13.0
.venv/bin/python -m pip install --quiet -e ".[rl,ray,zoo,dev]"
