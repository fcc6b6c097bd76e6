"""The LDP training-loss curve: block means of the per-step planner and IDM losses, as CSV and a plot.

Written next to a trained planner (``loss.csv``, ``loss.png``) so that whether a training budget
converged can be read off the run folder; the planning benchmark copies both beside its rows.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tcwm_gym.atomic import atomic_path, write_text_atomic

__all__ = ["loss_curve", "write_loss_curve"]


def loss_curve(hist: dict[str, list[float]], every: int = 0) -> list[dict[str, float]]:
    """Per-step losses averaged over consecutive blocks of ``every`` steps (default: ~100 points)."""
    n = len(hist["planner"])
    every = every or max(1, n // 100)
    return [{"step": min(i + every, n), "planner_loss": float(np.mean(hist["planner"][i:i + every])),
             "idm_loss": float(np.mean(hist["idm"][i:i + every]))} for i in range(0, n, every)]


def write_loss_curve(hist: dict[str, list[float]], out: Path) -> None:
    """``loss.csv`` and ``loss.png``: the training losses of planner and IDM (block means), log scale."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows = loss_curve(hist)
    lines = ["step,planner_loss,idm_loss"] + [f"{r['step']},{r['planner_loss']},{r['idm_loss']}" for r in rows]
    write_text_atomic(out / "loss.csv", "\n".join(lines) + "\n")
    fig = Figure(figsize=(5, 3))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    for key in ("planner_loss", "idm_loss"):
        ax.plot([r["step"] for r in rows], [r[key] for r in rows], label=key.replace("_", " "))
    ax.set_yscale("log")
    ax.set_xlabel("optimiser step")
    ax.set_ylabel("denoising MSE")
    ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(out / "loss.png", suffix=".png") as tmp:
        fig.savefig(tmp, dpi=100)

