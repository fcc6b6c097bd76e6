"""Options of ``tcwm train``: one frozen dataclass whose field docs are the CLI help.

The model's own options are :class:`~tcwm_gym.world_model.config.ModelConfig`'s; the trainer
is :mod:`tcwm_gym.world_model.train`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

__all__ = ["TrainConfig"]


@dataclass(frozen=True)
class TrainConfig:
    """Options of ``tcwm train`` (model options are the ModelConfig fields)."""

    dataset: str
    """Dataset .h5 collected with `tcwm collect`."""
    encoder: str = "efficientnet-lite0"
    """Encoder whose cached tokens are used (run `tcwm embed` first)."""
    cache: str | None = None
    """Token cache path (default: <dataset>.<encoder>.emb.h5)."""
    profile: Literal["cpu", "paper"] = "cpu"
    """Model size profile; explicit model options override it."""
    out: str | None = None
    """Run directory (default: runs/<task>-<method>-s<seed>)."""
    seed: int = 0
    """Seed of the split, initialisation and batch order."""
    steps: int = 3000
    """Optimiser steps (as many passes over the windows as needed); the LR schedule spans exactly this."""
    val_every: int = 250
    """Validate, log held-out NMSE and checkpoint every this many steps (and at the last step)."""
    warmup: float = 0.05
    """Fraction of --steps spent in the linear LR warm-up before the cosine decay."""
    batch_size: int = 64
    """Windows per batch."""
    lr: float = 5e-4
    """AdamW learning rate (cosine decay after a short warm-up)."""
    weight_decay: float = 1e-4
    """AdamW weight decay."""
    grad_clip: float = 1.0
    """Gradient-norm clip."""
    val_fraction: float = 0.15
    """Fraction of episodes held out for validation."""
    val_batches: int = 20
    """Validation batches per validation."""
    log_every: int = 20
    """Log the loss terms every this many steps."""
    max_minutes: float | None = None
    """Safety stop: end (after a checkpoint) past this wall time; the header then records schedule_cut."""
    threads: int | None = None
    """torch CPU threads (default: torch's own choice)."""
    device: str = "auto"
    """`auto` (CUDA when available), `cpu` or `cuda[:k]`."""
    resume: bool = False
    """Continue the run in --out from its last checkpoint."""
    vis_steps: int = 1500
    """Steps of the visualisation-only pixel decoder trained after the model (0: none)."""
    tensorboard: str | None = None
    """TensorBoard folder: the log.csv rows (loss terms, LR, validation incl. nmse_h1) also as scalars."""

    def __post_init__(self) -> None:
        for name in ("steps", "val_every", "batch_size", "val_batches", "log_every"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name}={v!r} must be a positive int")
        if not 0.0 <= self.warmup < 1.0:
            raise ValueError(f"warmup={self.warmup} must be in [0, 1)")
        if not 0.0 < self.val_fraction < 1.0:
            raise ValueError(f"val_fraction={self.val_fraction} must be in (0, 1)")
