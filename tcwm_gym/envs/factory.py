"""Builders behind the registered ids, default checkpoints and the per-process model cache.

``gym.make("TCWM-Wall-v0")`` calls :func:`make_latent_env` with ``task="wall"``;
``gym.make("TCWM-Wall-Goal-v0")`` calls :func:`make_planning_env`. Both load the world
model from ``checkpoint=`` or the task's default checkpoint
(``tcwm_gym/assets/checkpoints/<task>.safetensors``, built by ``tcwm build-default TASK``),
refuse a checkpoint trained for another task, and share one loaded model per
``(checkpoint, device, encoder backend)`` within the process.

Example:
    >>> import gymnasium as gym, tcwm_gym                                  # doctest: +SKIP
    >>> env = gym.make("TCWM-Wall-v0", checkpoint="runs/wall/best.safetensors",
    ...                latent="task", history=3)                            # doctest: +SKIP
    >>> env = gym.make("TCWM-Wall-v0", encoder_backend="onnxruntime")      # doctest: +SKIP
    >>> venv = make_latent_vec_env("wall", 4, checkpoint="runs/wall/best.safetensors",
    ...                            vectorization_mode="async")              # doctest: +SKIP
"""

from __future__ import annotations

import logging
import os
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym

if TYPE_CHECKING:  # torch-heavy imports stay out of module import time
    from tcwm_gym.envs.latent_wrapper import TCWMObservationWrapper, TCWMVectorObservationWrapper
    from tcwm_gym.envs.planning_env import TCWMPlanningEnv
    from tcwm_gym.world_model.api import TCWMWorldModel

__all__ = ["make_latent_vec_env_entry", "CHECKPOINT_DIR_ENV", "default_checkpoint", "checkpoint_task", "resolve_world_model", "clear_model_cache",
           "task_from_id", "make_latent_env", "make_planning_env", "make_latent_vec_env"]

log = logging.getLogger(__name__)

_CACHE: dict[tuple[str, int, int, str, str, str], "TCWMWorldModel"] = {}
_LOCK = threading.Lock()


CHECKPOINT_DIR_ENV = "TCWM_CHECKPOINT_DIR"
"""Environment variable naming a folder of ``<task>.safetensors`` that replaces the shipped defaults."""


def default_checkpoint(task: str) -> Path:
    """Where the default checkpoint of ``task`` lives (it may not exist yet).

    ``$TCWM_CHECKPOINT_DIR/<task>.safetensors`` when that variable is set, else the shipped
    ``tcwm_gym/assets/checkpoints/<task>.safetensors``.
    """
    root = os.environ.get(CHECKPOINT_DIR_ENV)
    base = Path(root).expanduser() if root else Path(__file__).resolve().parent.parent / "assets" / "checkpoints"
    return base / f"{task.lower()}.safetensors"


def checkpoint_task(path: str | Path) -> str:
    """The task a checkpoint was trained for (reads only its header)."""
    from tcwm_gym.world_model.checkpoint import read_header

    return str(read_header(path)["task"])


def _check_task(trained_for: str, task: str | None, where: str) -> None:
    if task is not None and trained_for.lower() != task.lower():
        raise ValueError(
            f"checkpoint {where} was trained for task {trained_for!r}, not {task.lower()!r}; "
            f"pass checkpoint= of a {task.lower()} model (or use the {trained_for} env)"
        )


def resolve_world_model(world_model: "TCWMWorldModel | str | Path | None", task: str | None,
                        device: str = "cpu", encoder_backend: str | None = None,
                        encoder_path: str | Path | None = None) -> "TCWMWorldModel":
    """A loaded world model for ``task`` from a model, a checkpoint path or the default.

    Loaded checkpoints are cached per (resolved path, file mtime and size, device, encoder
    backend and weights location), so many envs in one process share one model (it is used
    for inference only).

    Args:
        world_model: a loaded model, a checkpoint path, or ``None`` for the task's default.
        task: the task the model must have been trained for (``None``: not checked).
        device: torch device of the model.
        encoder_backend: ``"torch"`` or ``"onnxruntime"`` for the frozen encoder; ``None``
            keeps a given model's encoder and loads checkpoints with torch.
        encoder_path: local weights of the checkpoint's encoder (a DINOv2 folder or an
            EfficientNet ``.pth``), when not in its default place.

    Raises:
        FileNotFoundError: ``world_model=None`` and the task has no default checkpoint.
        ValueError: the model was trained for another task.
        CheckpointError: a missing, corrupt or encoder-mismatched checkpoint.
    """
    from tcwm_gym.encoders import load_encoder_from_info, weights_kwargs
    from tcwm_gym.encoders.onnx_backend import check_backend, with_backend
    from tcwm_gym.world_model.api import TCWMWorldModel, load_world_model
    from tcwm_gym.world_model.checkpoint import read_header

    backend = check_backend(encoder_backend) if encoder_backend is not None else None
    if isinstance(world_model, TCWMWorldModel):
        _check_task(world_model.task, task, "(given model)")
        if world_model.encoder is None or backend is None or world_model.encoder.backend == backend:
            return world_model
        return TCWMWorldModel(world_model.model, world_model.header, with_backend(world_model.encoder, backend),
                              world_model.visual_decoder)
    if world_model is None:
        if task is None:
            raise ValueError("no task to find a default checkpoint for; pass checkpoint=PATH")
        path = default_checkpoint(task)
        if not path.exists():
            raise FileNotFoundError(
                f"no default checkpoint for {task.lower()} at {path}; run `tcwm build-default {task.lower()}` "
                "or pass checkpoint=PATH"
            )
    else:
        path = Path(world_model).expanduser()
    path = path.resolve()
    header = read_header(path)
    _check_task(str(header["task"]), task, str(path))
    stat = path.stat()
    backend = backend or "torch"
    key = (str(path), stat.st_mtime_ns, stat.st_size, str(device), backend, str(encoder_path or ""))
    with _LOCK:
        if key not in _CACHE:
            log.info("loading world model %s on %s (encoder backend %s)", path, device, backend)
            weights = weights_kwargs(str(header["encoder"]["name"]), encoder_path and str(encoder_path))
            # The encoder is built here, not through load_world_model's **encoder_kwargs: its
            # first parameter is called ``path``, which DINOv2's weights keyword would collide with.
            encoder = load_encoder_from_info(header["encoder"], backend=backend, **weights)
            _CACHE[key] = load_world_model(path, encoder=encoder, device=device)
        return _CACHE[key]


def clear_model_cache() -> None:
    """Forget every cached world model (frees memory once no env uses them)."""
    with _LOCK:
        _CACHE.clear()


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
        checkpoint: world model checkpoint (default: :func:`default_checkpoint`).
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
                  render_mode=render_mode, **task_kwargs)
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
        checkpoint: world model checkpoint (default: :func:`default_checkpoint`).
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
                        image_size=_image_size(wm, image_size), **env_kwargs)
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
