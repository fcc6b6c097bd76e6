#!/usr/bin/env bash
# The main job on the offline default, small: collect -> embed -> train -> eval -> wrap -> act.
# Everything lands in ${DEMO_DIR:-demo_run}/. About 9 minutes on 2 quiet CPU cores (benchmarks/results/demo.md).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export MUJOCO_GL=egl OMP_NUM_THREADS=1
. .venv/bin/activate
exec tcwm demo --out "${DEMO_DIR:-demo_run}" "$@"
