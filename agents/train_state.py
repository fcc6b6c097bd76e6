"""Resumable training state: what a killed training loop needs to continue exactly where it stopped.

A loop that trains for minutes to an hour on this CPU (the LDP planner and IDM) writes its state every
few hundred steps, atomically, next to its outputs: the weights and optimiser of every trained module, the
LR schedule, the step, the loss history, and every random stream the loop draws from (torch's global
generator and a NumPy generator). Restored, the rest of the run is the one an uninterrupted run would
have made, so a resumed result is the same result.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np
import torch

from tcwm_gym.atomic import atomic_path

__all__ = ["load_train_state", "save_train_state"]

log = logging.getLogger(__name__)


def save_train_state(path: str | Path, modules: dict[str, torch.nn.Module], opt: torch.optim.Optimizer,
                     sched: Any, step: int, hist: dict[str, list[float]], gen: np.random.Generator,
                     key: dict[str, Any], elapsed_s: float) -> None:
    """Write the loop's state after ``step`` steps to ``path`` (temp file + rename).

    ``key`` identifies the run (its settings and data summary): a state with another key is not resumed.
    """
    state = {"modules": {k: m.state_dict() for k, m in modules.items()}, "opt": opt.state_dict(),
             "sched": sched.state_dict(), "step": int(step), "hist": hist, "np_rng": gen.bit_generator.state,
             "torch_rng": torch.get_rng_state(), "key": key, "elapsed_s": float(elapsed_s)}
    with atomic_path(Path(path), suffix=".pt") as tmp:
        torch.save(state, tmp)


def load_train_state(path: str | Path, modules: dict[str, torch.nn.Module], opt: torch.optim.Optimizer,
                     sched: Any, gen: np.random.Generator, key: dict[str, Any]) -> dict[str, Any] | None:
    """Restore a state written by :func:`save_train_state` into the loop's objects.

    Returns:
        ``{"step", "hist", "elapsed_s"}`` of the restored state; ``None`` where ``path`` does not exist or was
        written by another run (other ``key``), so the loop starts from scratch.

    Raises:
        ValueError: ``path`` is corrupt or truncated (the fix: delete it and train from scratch).
    """
    path = Path(path)
    if not path.exists():
        return None
    try:
        state = torch.load(path, map_location="cpu", weights_only=False)
        ok = isinstance(state, dict) and {"modules", "opt", "sched", "step", "key"} <= set(state)
    except Exception as err:  # noqa: BLE001 - any unreadable file gets the same one-line fix
        raise ValueError(f"training state {path} is corrupt or truncated ({type(err).__name__}); delete it to "
                         "train from scratch") from err
    if not ok:
        raise ValueError(f"training state {path} is not one this loop wrote; delete it to train from scratch")
    if state["key"] != key:
        log.warning("%s was written by a run with other settings or data; training from scratch", path)
        return None
    for name, module in modules.items():
        module.load_state_dict(state["modules"][name])
    opt.load_state_dict(state["opt"])
    sched.load_state_dict(state["sched"])
    gen.bit_generator.state = state["np_rng"]
    torch.set_rng_state(state["torch_rng"])
    return {"step": int(state["step"]), "hist": state["hist"], "elapsed_s": float(state["elapsed_s"])}
