"""The run folder of a resumable SB3 SAC run: learning curve, checkpoint, and its checks.

``OUT/evaluations.csv`` holds the learning curve (rewritten atomically after every
evaluation); ``OUT/ckpt/`` the resume point (model, replay buffer, then ``state.json`` last,
so a checkpoint counts only when whole); ``OUT/config.json`` the options a resumed run must
share.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import gymnasium as gym

from tcwm_gym.atomic import atomic_path, write_text_atomic
from tcwm_gym.errors import CheckpointError

__all__ = ["CURVE_COLUMNS", "write_curve", "read_curve", "save_checkpoint", "load_checkpoint", "check_same_run",
           "finished_curve"]

CURVE_COLUMNS = ("step", "return_mean", "return_std", "wall_s")


def write_curve(path: Path, curve: list[dict[str, float]]) -> None:
    """Write the learning curve as ``evaluations.csv`` (atomically; ``wall_s``: run time at the evaluation)."""
    lines = [",".join(CURVE_COLUMNS)] + [",".join(str(c.get(k, math.nan)) for k in CURVE_COLUMNS) for c in curve]
    write_text_atomic(path, "\n".join(lines) + "\n")


def read_curve(path: Path) -> list[dict[str, float]]:
    """The curve :func:`write_curve` wrote (files from before ``wall_s`` existed read it as NaN)."""
    with path.open(newline="") as fh:
        return [{"step": int(r["step"]), "return_mean": float(r["return_mean"]), "return_std": float(r["return_std"]),
                 "wall_s": float(r.get("wall_s") or math.nan)} for r in csv.DictReader(fh)]


def save_checkpoint(model: Any, ckpt: Path, state: dict[str, Any]) -> None:
    """Save ``ckpt/model.zip``, ``ckpt/replay_buffer.pkl``, then ``ckpt/state.json``.

    Both big files are written to temporary names first and renamed only once both are
    complete; ``state.json`` comes last, so a checkpoint is valid only when it is whole, and a
    crash mid-write leaves the previous checkpoint in place. Saved from the callback of step
    ``n``, the buffer holds the ``n - 1`` transitions before it (SB3 stores step ``n``'s after the
    callback), so a resumed run lacks that one transition.
    """
    with atomic_path(ckpt / "model.zip", suffix=".zip") as m, \
            atomic_path(ckpt / "replay_buffer.pkl", suffix=".pkl") as b:
        model.save(m)
        model.save_replay_buffer(b)
    write_text_atomic(ckpt / "state.json", json.dumps(state))


def load_checkpoint(ckpt: Path, env: gym.Env, **load_kw: Any) -> tuple[Any, dict[str, Any]] | None:
    """The SAC model (replay buffer loaded, on ``env``) and state of checkpoint ``ckpt``; None without one.

    Raises:
        CheckpointError: the checkpoint is truncated, corrupt or inconsistent (one line naming
            the fix: delete the folder to restart the run).
    """
    from stable_baselines3 import SAC

    state_path = ckpt / "state.json"
    if not state_path.exists():
        return None  # none saved yet, or the first one was cut before it was complete
    fix = f"delete {ckpt} to restart the run"
    try:
        state = json.loads(state_path.read_text())
        n, state["curve"] = int(state["num_timesteps"]), list(state["curve"])
    except (ValueError, KeyError, TypeError) as exc:
        raise CheckpointError(f"{state_path} is corrupt ({type(exc).__name__}): {fix}") from None
    try:
        model = SAC.load(ckpt / "model.zip", env=env, **load_kw)
        model.load_replay_buffer(ckpt / "replay_buffer.pkl")
    except Exception as exc:  # SB3/pickle/zip raise many kinds on a truncated file
        first = (str(exc).splitlines() or [""])[0][:120]
        raise CheckpointError(f"checkpoint {ckpt} is unreadable ({type(exc).__name__}: {first}): {fix}") from exc
    rb, stored = model.replay_buffer, n - 1  # SB3 stores step n's transition after the callback that saved it
    if model.num_timesteps != n or rb.pos != stored % rb.buffer_size or rb.full != (stored >= rb.buffer_size):
        raise CheckpointError(f"checkpoint {ckpt} is inconsistent (state.json at step {n}, model at step "
                              f"{model.num_timesteps}, replay buffer at {rb.pos}): {fix}")
    return model, state


def check_same_run(out: Path, cfg: Any, fields: tuple[str, ...]) -> None:
    """Refuse to resume (or reuse) a run folder whose ``config.json`` differs from ``cfg`` on ``fields``."""
    path = out / "config.json"
    if not path.exists():
        return
    try:
        stored = json.loads(path.read_text())
    except ValueError:
        raise CheckpointError(f"{path} is corrupt: delete {out} to restart the run") from None
    default = type(cfg)()
    diff = [f"{k}={stored.get(k, getattr(default, k))!r} (now {getattr(cfg, k)!r})" for k in fields
            if stored.get(k, getattr(default, k)) != getattr(cfg, k)]
    if diff:
        raise CheckpointError(f"{out} holds another run ({', '.join(diff)}): pass another --out, or --no-resume "
                              "to start it over")


def finished_curve(out: Path, total_steps: int) -> list[dict[str, float]] | None:
    """The stored curve of a finished run (``model.zip`` and a curve that reaches ``total_steps``), else None."""
    if not ((out / "model.zip").exists() and (out / "evaluations.csv").exists()):
        return None
    try:
        curve = read_curve(out / "evaluations.csv")
    except (ValueError, KeyError):
        return None
    return curve if curve and curve[-1]["step"] == total_steps else None
