"""Held-out evaluation of trained world models (``tcwm eval``).

Modules:

* ``evaluate``: :func:`~tcwm_gym.evaluation.evaluate.evaluate`, the whole of ``tcwm eval``;
* ``rollout``: the validation pass (encode held-out episodes, roll the model out open loop);
* ``metrics`` / ``probes``: normalised latent error, SSIM / PSNR, utilisation; ridge probes;
* ``figures``: the PNG figures;
* ``visual``: training of the visualisation-only pixel decoder (called by ``tcwm train``).

Names are imported lazily, so importing one module does not import the others.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {"evaluate": "tcwm_gym.evaluation.evaluate"}

__all__ = list(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'tcwm_gym.evaluation' has no attribute {name!r}")
