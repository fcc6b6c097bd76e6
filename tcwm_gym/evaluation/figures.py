"""PNG figures of ``tcwm eval``: rollout strip, rollout error, training curves, latent spread, proprio dims.

(The figures of the assumption checks and of the robustness check are in
:mod:`tcwm_gym.evaluation.check_figures`.)

Figures are drawn on a bare :class:`matplotlib.figure.Figure` with the Agg canvas, so
nothing here touches pyplot's global state or needs a display, and each PNG is written
atomically (temp file + rename).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from tcwm_gym.atomic import atomic_path

__all__ = ["new_figure", "save_figure", "rollout_strip", "rollout_error", "training_curves", "latent_std",
           "proprio_dims"]


def new_figure(w: float, h: float) -> Any:
    """A ``w x h`` inch figure on its own Agg canvas (no pyplot state, no display)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Any, path: Path) -> Path:
    """Write ``fig`` as a PNG atomically (temp file + rename); returns ``path``."""
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    return path


def rollout_strip(path: Path, truth: Sequence[np.ndarray], decoded: Sequence[np.ndarray | None],
                  labels: Sequence[str]) -> Path:
    """Ground-truth frames above decoded predicted frames, one row pair per window.

    The frames are tiled into one mosaic (one ``imshow``), which keeps this fast for long horizons.

    Args:
        path: output PNG.
        truth: per window, uint8 ``(C, S, S, 3)`` frames (context frame then horizons 1..K).
        decoded: per window, the decoded frames at the same steps, or None without a decoder.
        labels: column titles (at least ``C``).
    """
    cols = max([len(labels)] + [len(t) for t in truth])
    size = max([t.shape[1] for t in truth] + [d.shape[1] for d in decoded if d is not None] + [8])
    gap = max(1, size // 16)
    rows = [r for w, gt in enumerate(truth) for r in ((gt, f"win {w}\ntruth"), (decoded[w], "predicted"))]
    cell = size + gap
    mosaic = np.full((max(1, len(rows)) * cell + gap, cols * cell + gap, 3), 255, np.uint8)
    for r, (frames, _) in enumerate(rows):
        for c in range(len(frames) if frames is not None else 0):
            f = _fit(frames[c], size)
            mosaic[gap + r * cell : gap + r * cell + size, gap + c * cell : gap + c * cell + size] = f
    fig = new_figure(0.75 * cols + 1.2, 0.8 * max(1, len(rows)) + 0.7)
    ax = fig.add_axes((0.1, 0.02, 0.88, 0.86))
    ax.imshow(mosaic, interpolation="nearest")
    ax.set_xticks([gap + c * cell + size / 2 for c in range(len(labels))], labels, fontsize=7)
    ax.xaxis.tick_top()
    ax.set_yticks([gap + r * cell + size / 2 for r in range(len(rows))], [n for _, n in rows], fontsize=7)
    ax.tick_params(length=0)
    for sp in ax.spines.values():
        sp.set_visible(False)
    for r, (frames, _) in enumerate(rows):
        if frames is None:
            ax.text(gap + cell * cols / 2, gap + r * cell + size / 2, "no visual decoder in this checkpoint",
                    ha="center", va="center", fontsize=8)
    fig.suptitle("open-loop rollout: ground truth vs decoded prediction", fontsize=9)
    return save_figure(fig, path)


def _fit(frame: np.ndarray, size: int) -> np.ndarray:
    """Nearest-neighbour resize of one uint8 frame to ``size x size`` (mosaic cells are square)."""
    h, w = frame.shape[:2]
    if (h, w) == (size, size):
        return frame
    return frame[(np.arange(size) * h) // size][:, (np.arange(size) * w) // size]


def rollout_error(path: Path, rollout: dict[str, Any]) -> Path:
    """Normalised latent MSE and probe R² of the predicted latents against the horizon."""
    h = np.asarray(rollout["horizon"])
    fig = new_figure(9.0, 3.4)
    ax = fig.add_subplot(1, 2, 1)
    ax.plot(h, rollout["latent_nmse"], "o-", label="model")
    ax.plot(h, rollout["latent_nmse_copy_last"], "s--", color="gray", label="copy last frame")
    ax.axhline(1.0, color="k", lw=0.6, ls=":")
    ax.set_xlabel("horizon (model steps)")
    ax.set_ylabel("latent MSE / target variance")
    ax.legend(fontsize=7)
    ax = fig.add_subplot(1, 2, 2)
    for group, vals in rollout["state_r2"].items():
        ax.plot(h, np.maximum(np.asarray(vals, dtype=np.float64), -0.2), "o-", label=group)
    ax.set_xlabel("horizon (model steps)")
    ax.set_ylabel("probe R² on predicted latent (floor -0.2)")
    ax.set_ylim(-0.2, 1.02)
    ax.legend(fontsize=7)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.14, top=0.92, wspace=0.3)
    return save_figure(fig, path)


def training_curves(path: Path, log_csv: Path) -> Path | None:
    """Loss terms of ``log.csv`` against the step (train and val); None when the log is missing or empty."""
    log_csv = Path(log_csv)
    if not log_csv.exists():
        return None
    with log_csv.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    skip = {"split", "epoch", "passes", "step", "minutes", "lr"}
    terms = [k for k in (rows[0].keys() if rows else []) if k not in skip
             and any(_num(r.get(k)) is not None for r in rows)]
    if not terms:
        return None
    cols = min(3, len(terms))
    nrows = math.ceil(len(terms) / cols)
    fig = new_figure(3.6 * cols, 2.7 * nrows)
    for i, term in enumerate(terms):
        ax = fig.add_subplot(nrows, cols, i + 1)
        for split, style in (("train", "-"), ("val", "o-")):
            pts = [(_num(r["step"]), _num(r.get(term))) for r in rows if r.get("split") == split]
            pts = [(s, v) for s, v in pts if s is not None and v is not None]
            if pts:
                s, v = zip(*pts)
                ax.plot(s, v, style, ms=3, label=split)
        vals = [v for v in (_num(r.get(term)) for r in rows) if v is not None]
        if min(vals) > 0 and max(vals) / min(vals) > 20:  # log only where the curve spans decades
            ax.set_yscale("log")
        ax.tick_params(labelsize=7)
        ax.set_title(term, fontsize=9)
        ax.set_xlabel("step", fontsize=8)
        ax.legend(fontsize=7)
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.1, top=0.93, wspace=0.3, hspace=0.5)
    return save_figure(fig, path)


def _num(v: Any) -> float | None:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def latent_std(path: Path, std: np.ndarray, task_dims: np.ndarray | None = None, threshold: float = 1e-3) -> Path:
    """Per-dimension std of the pooled validation latents, sorted (z^s dims marked)."""
    std = np.asarray(std, dtype=np.float64)
    order = np.argsort(std)[::-1]
    fig = new_figure(6.0, 3.2)
    ax = fig.add_subplot(1, 1, 1)
    x = np.arange(len(std))
    ax.semilogy(x, np.maximum(std[order], 1e-12), "-", color="C0", label="all dims")
    if task_dims is not None and len(task_dims):
        mark = np.isin(order, task_dims)
        ax.semilogy(x[mark], np.maximum(std[order][mark], 1e-12), "o", ms=3, color="C1", label="z^s dims")
    ax.axhline(threshold, color="r", lw=0.8, ls="--", label=f"collapsed (< {threshold:g})")
    ax.set_xlabel("latent dim (sorted)")
    ax.set_ylabel("std over validation frames")
    ax.legend(fontsize=7)
    fig.subplots_adjust(left=0.12, right=0.97, bottom=0.15, top=0.95)
    return save_figure(fig, path)


def proprio_dims(path: Path, table: dict[str, Any], floor: float = -1.0) -> Path:
    """Proprio R² per dimension: encoded latent (the ceiling) beside predicted h=1 and h=5.

    Bars below ``floor`` are cut there and labelled with their value, so one very negative
    dimension does not flatten the rest.
    """
    names = list(table["names"])
    series = [("encoded", table["encoded_r2"], "0.6")]
    series += [(f"predicted h={k.removeprefix('predicted_r2_h')}", table[k], c)
               for k, c in (("predicted_r2_h1", "C0"), ("predicted_r2_h5", "C1")) if k in table]
    height = max(2.5, 0.8 + 0.09 * len(names) * len(series))
    fig = new_figure(6.0, height)
    ax = fig.add_subplot(1, 1, 1)
    y, w = np.arange(len(names)), 0.8 / len(series)
    for j, (label, vals, color) in enumerate(series):
        v = np.array([np.nan if x is None else x for x in vals], dtype=np.float64)
        pos = y + (j - (len(series) - 1) / 2) * w
        ax.barh(pos, np.maximum(v, floor), height=w, color=color, label=label)
        for p, x in zip(pos, v):
            if np.isfinite(x) and x < floor:
                ax.text(floor + 0.02, p, f"{x:.2f}", va="center", fontsize=5, color="w")
    ax.set_yticks(y)
    ax.set_yticklabels(names, fontsize=6)
    ax.invert_yaxis()
    ax.set_xlim(floor, 1.05)
    ax.axvline(0.0, color="k", lw=0.6)
    ax.set_xlabel("R² of the proprio probe (held-out)")
    ax.legend(fontsize=6, loc="lower left")
    fig.subplots_adjust(left=0.28, right=0.97, bottom=0.5 / height, top=1 - 0.1 / height)
    return save_figure(fig, path)
