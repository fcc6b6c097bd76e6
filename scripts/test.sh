#!/usr/bin/env bash
# Set up (if needed) and run the default, fast test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export MUJOCO_GL=egl OMP_NUM_THREADS=1
.venv/bin/python -m pytest "$@"
