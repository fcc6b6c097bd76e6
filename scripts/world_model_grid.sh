#!/bin/bash
# The world-model benchmark grid at 3 000 steps, in priority order (hours of CPU).
# Every stage is resumable by row and inside a run: re-run this script to continue where it stopped.
# Collects and embeds any default dataset it needs first (runs/defaults/<task>/, as `tcwm build-default`).
set -euo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL="${MUJOCO_GL:-egl}" OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}" MPLBACKEND=Agg
PY="${PY:-.venv/bin/python}"
wm() { "$PY" -m benchmarks.world_model --steps 3000 --quiet-wait "${QUIET_WAIT:-0}" "$@"; }

wm --tasks wall reacher --variants tcwm dinowm --seeds 0 1                       # TC-WM vs DINO-WM
wm --tasks lift --variants tcwm no_align dinowm --seeds 0 1                      # paper checks need these
wm --tasks wall reacher --variants no_align --seeds 0 1
wm --tasks pointmaze pusht cheetah hopper --variants tcwm dinowm --seeds 0 1
# TC-WM-sized rows (10-20 min each) before the DINO-WM rows (45-110 min) and the Square collection,
# so that an interrupted session lands as many rows as it can.
wm --tasks can --variants tcwm --seeds 0 1
wm --tasks wall reacher lift --variants tcwm --seeds 2                           # third seed
# One ablation at a time over both seeds, so that each one lands as a comparable pair.
for v in rp no_rec mlp no_sdyn ds8 ds32; do wm --tasks wall reacher lift --variants "$v" --seeds 0 1; done
wm --tasks wall reacher lift --variants muzero --seeds 0 1
wm --tasks can square --variants tcwm dinowm --seeds 0 1
wm --tasks wall reacher lift --variants dinowm --seeds 2                         # third seed
echo "world-model grid complete"
