"""Builders behind the registered ids.

``gym.make("TCWM-Wall-v0")`` calls :func:`make_latent_env` with ``task="wall"``;
``gym.make("TCWM-Wall-Goal-v0")`` calls :func:`make_planning_env`. Both load the world
model from ``checkpoint=`` or the task's default checkpoint
(``tcwm_gym/assets/checkpoints/<task>.safetensors``, built by ``tcwm build-default TASK``),
refuse a checkpoint trained for another task, and share one loaded model per
``(checkpoint, device, encoder backend)`` within the process: all of that is
:func:`~tcwm_gym.envs.model_source.resolve_world_model`'s.

Example:
    >>> import gymnasium as gym, tcwm_gym                                  # doctest: +SKIP
    >>> env = gym.make("TCWM-Wall-v0", checkpoint="runs/wall/best.safetensors",
    ...                latent="task", history=3)                            # doctest: +SKIP
    >>> env = gym.make("TCWM-Wall-v0", encoder_backend="onnxruntime")      # doctest: +SKIP
    >>> venv = make_latent_vec_env("wall", 4, checkpoint="runs/wall/best.safetensors",
    ...                            vectorization_mode="async")              # doctest: +SKIP
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym

from tcwm_gym.envs.model_source import resolve_world_model

if TYPE_CHECKING:  # torch-heavy imports stay out of module import time
    from tcwm_gym.envs.latent_wrapper import TCWMObservationWrapper, TCWMVectorObservationWrapper
    from tcwm_gym.envs.planning_env import TCWMPlanningEnv
    from tcwm_gym.world_model.api import TCWMWorldModel

__all__ = ["task_from_id", "make_latent_env", "make_planning_env", "make_latent_vec_env", "make_latent_vec_env_entry"]


def task_from_id(task_or_id: str) -> str:
    """``"wall"``, ``"TCWM-Wall-v0"``, ``"TCWMTask-Wall-v0"`` or ``"TCWM-Wall-Goal-v0"`` -> ``"wall"``."""
    from tcwm_gym.envs.registration import ENV_NAMES

    key = task_or_id.split(":")[-1]
    for prefix in ("TCWMTask-", "TCWM-"):
        if key.startswith(prefix):
            key = key[len(prefix):].removesuffix("-v0").removesuffix("-Goal")
            break
    by_name = {v.lower(): k for k, v in ENV_NAMES.items()}
    name = by_name.get(key.lower(), key.lower())
    if name not in ENV_NAMES:
        raise ValueError(f"unknown task or id {task_or_id!r}; choose one of: {', '.join(ENV_NAMES)}")
    return name


def _image_size(wm: "TCWMWorldModel", image_size: int | None) -> int | None:
    if image_size is not None:
        return int(image_size)
    recorded = wm.header.get("image_size")
    return int(recorded) if recorded else None


def make_latent_env(task: str, checkpoint: str | Path | None = None, latent: str = "pooled", history: int = 1,
                    image_size: int | None = None, max_episode_steps: int | None = None,
                    render_mode: str | None = None, device: str = "cpu", encoder_backend: str | None = None,
                    encoder_path: str | Path | None = None, **task_kwargs: Any) -> "TCWMObservationWrapper":
    """``TaskEnv`` + ``TCWMObservationWrapper`` (the ``TCWM-<Name>-v0`` envs).

    Args:
        task: task id.
        checkpoint: world model checkpoint (default: :func:`~tcwm_gym.envs.model_source.default_checkpoint`).
        latent: ``"pooled"`` | ``"flat"`` | ``"task"``.
        history: latents stacked per observation.
        image_size: rendered frame size (default: the checkpoint's recorded image size).
        max_episode_steps: truncation step (default: the task's ``max_steps``).
        render_mode: ``None`` or ``"rgb_array"``.
        device: torch device of the world model.
        encoder_backend: ``"torch"`` (default) or ``"onnxruntime"`` (faster on CPU, same latents to ~1e-5).
        encoder_path: local weights of the checkpoint's encoder (e.g. a DINOv2 folder).
        **task_kwargs: task constructor options.
    """
    from tcwm_gym.envs.latent_wrapper import TCWMObservationWrapper
    from tcwm_gym.envs.task_env import TaskEnv

    wm = resolve_world_model(checkpoint, task, device=device, encoder_backend=encoder_backend,
                             encoder_path=encoder_path)
    env = TaskEnv(task, image_size=_image_size(wm, image_size), max_episode_steps=max_episode_steps,
                  render_mode=render_mode, **{**wm.task_options, **task_kwargs})
    return TCWMObservationWrapper(env, wm, latent=latent, history=history)


def make_planning_env(task: str, checkpoint: str | Path | None = None, image_size: int | None = None,
                      device: str = "cpu", encoder_backend: str | None = None,
                      encoder_path: str | Path | None = None, **kwargs: Any) -> "TCWMPlanningEnv":
    """A :class:`TCWMPlanningEnv` (the ``TCWM-<Name>-Goal-v0`` envs); ``kwargs`` go to its constructor.

    ``encoder_backend`` and ``encoder_path`` are as in :func:`make_latent_env`.
    """
    from tcwm_gym.envs.planning_env import TCWMPlanningEnv

    wm = resolve_world_model(checkpoint, task, device=device, encoder_backend=encoder_backend,
                             encoder_path=encoder_path)
    return TCWMPlanningEnv(task, wm, image_size=_image_size(wm, image_size), **kwargs)


def make_latent_vec_env(task_or_id: str, num_envs: int, checkpoint: str | Path | None = None,
                        vectorization_mode: str = "sync", latent: str = "pooled", history: int = 1,
                        image_size: int | None = None, vector_kwargs: dict[str, Any] | None = None,
                        device: str = "cpu", encoder_backend: str | None = None,
                        encoder_path: str | Path | None = None, **env_kwargs: Any) -> "TCWMVectorObservationWrapper":
    """``num_envs`` TaskEnvs in a vector env, encoded in one batch in this process.

    Args:
        task_or_id: a task id or any of its registered env ids.
        num_envs: number of sub-envs.
        checkpoint: world model checkpoint (default: :func:`~tcwm_gym.envs.model_source.default_checkpoint`).
        vectorization_mode: ``"sync"`` or ``"async"`` (workers use ``forkserver`` unless
            ``vector_kwargs["context"]`` says otherwise: ``fork`` hangs once torch ran).
        latent: ``"pooled"`` | ``"flat"`` | ``"task"``.
        history: latents stacked per observation.
        image_size: frame size (default: the checkpoint's recorded image size).
        vector_kwargs: extra ``gym.make_vec`` vector options.
        device: torch device of the world model.
        encoder_backend: ``"torch"`` (default) or ``"onnxruntime"`` for the batched encoder call.
        encoder_path: local weights of the checkpoint's encoder (e.g. a DINOv2 folder).
        **env_kwargs: :class:`TaskEnv` options (``max_episode_steps``, task options).

    Example:
        >>> venv = make_latent_vec_env("wall", 4, checkpoint="wall.safetensors")  # doctest: +SKIP
        >>> obs, infos = venv.reset(seed=0)   # obs: float32 (4, d)                # doctest: +SKIP
    """
    from tcwm_gym.envs.latent_wrapper import TCWMVectorObservationWrapper
    from tcwm_gym.envs.registration import ENV_NAMES, register_envs

    task = task_from_id(task_or_id)
    wm = resolve_world_model(checkpoint, task, device=device, encoder_backend=encoder_backend,
                             encoder_path=encoder_path)
    vkw = dict(vector_kwargs or {})
    if vectorization_mode == "async":
        vkw.setdefault("context", "forkserver")
    elif vectorization_mode != "sync":
        raise ValueError(f"vectorization_mode must be 'sync' or 'async', got {vectorization_mode!r}")
    register_envs()
    venv = gym.make_vec(f"TCWMTask-{ENV_NAMES[task]}-v0", num_envs=int(num_envs),
                        vectorization_mode=vectorization_mode, vector_kwargs=vkw,
                        image_size=_image_size(wm, image_size), **{**wm.task_options, **env_kwargs})
    return TCWMVectorObservationWrapper(venv, wm, latent=latent, history=history, task=task)


def make_latent_vec_env_entry(num_envs: int, task: str, sub_envs: str = "sync", **kwargs: Any
                              ) -> "TCWMVectorObservationWrapper":
    """The ``vector_entry_point`` of the ``TCWM-<Name>-v0`` ids (what ``gym.make_vec`` calls).

    ``gym.make_vec("TCWM-Wall-v0", num_envs=4)`` returns the batched latent vector env
    (one encoder call for all sub-envs); ``sub_envs="async"`` runs the simulators in worker
    processes. ``gym.make_vec(..., vectorization_mode="async")`` still works too, with a
    world model per worker instead of one batched call.
    """
    return make_latent_vec_env(task, num_envs, vectorization_mode=sub_envs, **kwargs)
