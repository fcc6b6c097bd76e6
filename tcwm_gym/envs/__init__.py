"""Gymnasium integration: the task env, latent observation wrappers, the planning env, ids.

Names are imported lazily, so ``import tcwm_gym`` (which registers the env ids) stays cheap
and never imports torch; the first use of a wrapper or of the planning env does.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "TaskEnv": "tcwm_gym.envs.task_env",
    "TCWMObservationWrapper": "tcwm_gym.envs.latent_wrapper",
    "TCWMVectorObservationWrapper": "tcwm_gym.envs.latent_wrapper",
    "LATENT_MODES": "tcwm_gym.envs.latent_wrapper",
    "TCWMPlanningEnv": "tcwm_gym.envs.planning_env",
    "StateObservation": "tcwm_gym.envs.baseline_obs",
    "PixelObservation": "tcwm_gym.envs.baseline_obs",
    "FrozenEmbeddingObservation": "tcwm_gym.envs.baseline_obs",
    "default_checkpoint": "tcwm_gym.envs.model_source",
    "resolve_world_model": "tcwm_gym.envs.model_source",
    "clear_model_cache": "tcwm_gym.envs.model_source",
    "make_latent_env": "tcwm_gym.envs.factory",
    "make_planning_env": "tcwm_gym.envs.factory",
    "make_latent_vec_env": "tcwm_gym.envs.factory",
    "ENV_NAMES": "tcwm_gym.envs.registration",
    "register_envs": "tcwm_gym.envs.registration",
}

__all__ = list(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'tcwm_gym.envs' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
