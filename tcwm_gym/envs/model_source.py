"""Where an env's world model comes from: a loaded model, a checkpoint path or the task's default.

:func:`resolve_world_model` is the one place that turns ``checkpoint=`` / a path / a loaded
:class:`~tcwm_gym.world_model.api.TCWMWorldModel` into a model. The builders of
:mod:`tcwm_gym.envs.factory`, the observation wrappers and the planning env all call it, and
it imports none of them, so the env modules form no import cycle. A checkpoint is loaded once
per ``(file, device, encoder backend, weights location)`` and shared within the process.

Only the standard library is imported at module import time: ``import tcwm_gym`` stays torch-free.

Example:
    >>> wm = resolve_world_model("runs/wall/best.safetensors", "wall")    # doctest: +SKIP
    >>> resolve_world_model(wm, "wall") is wm                              # doctest: +SKIP
    True
"""

from __future__ import annotations

import logging
import os
import threading
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # torch-heavy imports stay out of module import time
    from tcwm_gym.world_model.api import TCWMWorldModel

__all__ = ["CHECKPOINT_DIR_ENV", "default_checkpoint", "checkpoint_task", "resolve_world_model", "clear_model_cache"]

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
            _CACHE[key] = load_world_model(path, device=device, encoder_path=encoder_path, backend=backend)
        return _CACHE[key]


def clear_model_cache() -> None:
    """Forget every cached world model (frees memory once no env uses them)."""
    with _LOCK:
        _CACHE.clear()
