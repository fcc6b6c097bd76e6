"""tcwm-gym: task-centric world models on frozen visual foundation embeddings.

``import tcwm_gym`` registers the Gymnasium ids (cheaply: no torch import) and exposes
the main entry points lazily::

    import gymnasium as gym, tcwm_gym
    env = gym.make("TCWM-Cheetah-v0")
    wm = tcwm_gym.load_world_model("runs/wall/best.safetensors")
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

from tcwm_gym.envs import registration as _registration  # noqa: E402,F401  (registers the env ids)

_LAZY = {
    "load_world_model": "tcwm_gym.world_model.api",
    "make_task": "tcwm_gym.tasks.registry",
    "load_encoder": "tcwm_gym.encoders.registry",
    "OfflineDataset": "tcwm_gym.data.dataset",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'tcwm_gym' has no attribute {name!r}")
