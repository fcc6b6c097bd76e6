#!/usr/bin/env bash
# Set up a fresh Debian / Python 3.11 machine: system packages for headless rendering,
# a virtual environment in .venv, and the package with its pinned dependencies.
# Idempotent: a second run only checks what is already there.
set -euo pipefail
cd "$(dirname "$0")/.."

PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null 2>&1 || PY=python3

# Headless MuJoCo rendering through Mesa (EGL / OSMesa).
need_pkgs=()
for p in libegl1 libgl1 libosmesa6; do
  dpkg -s "$p" >/dev/null 2>&1 || need_pkgs+=("$p")
done
if [ ${#need_pkgs[@]} -gt 0 ]; then
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  echo "[setup] installing system packages: ${need_pkgs[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_pkgs[@]}" >/dev/null
fi

if [ ! -x .venv/bin/python ]; then
  echo "[setup] creating .venv with $($PY --version)"
  "$PY" -m venv .venv
fi
. .venv/bin/activate
python -m pip install -q --upgrade pip
# torch first and pinned: an unpinned resolver pick would pull a multi-GB CUDA build.
python -m pip install -q "torch==2.13.0"
# The test extra brings the optional backends the suite exercises (onnxruntime, transformers,
# tensorboard) at versions that keep numpy 1.26.4, which robosuite 1.5.2 needs.
python -m pip install -q -e ".[test]"
# Fail here, not in a test, if a resolver pick ever breaks a pin (e.g. a numpy 2 dependency).
python -m pip check
echo "[setup] ready: $(python -c 'import tcwm_gym, torch; print("tcwm-gym", tcwm_gym.__version__, "torch", torch.__version__)')"
