"""PNG figures of the paper's checks: A1 / A2 / A4 in one figure (as the paper's), robustness in another.

``assumption_checks.png``: (a) the A1 sensitivity ratio's histogram with its median and 5th /
95th percentiles, (b) the A2 scatter of latent against embedding distances, (c) the A4 probe
R² of z^s and z^c, total and per dim. ``robustness.png``: one input frame under each
condition, then decoded-image SSIM, latent NMSE and proprio R² against the horizon per
condition. Drawn like :mod:`tcwm_gym.evaluation.figures` (bare Agg figures, atomic writes).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from tcwm_gym.evaluation.figures import new_figure, save_figure

__all__ = ["assumption_checks", "robustness"]


def _finite(v: Any) -> bool:
    return v is not None and isinstance(v, (int, float)) and math.isfinite(v)


def _sensitivity_panel(ax: Any, ratios: np.ndarray, a1: dict[str, Any]) -> None:
    if len(ratios):
        ax.hist(ratios, bins=min(60, max(10, len(ratios) // 20)), color="C0", alpha=0.8)
        for key, style in (("median", "-"), ("p5", "--"), ("p95", "--")):
            ax.axvline(a1[key], color="k", ls=style, lw=0.9, label=f"{key} {a1[key]:.3g}")
        ax.legend(fontsize=7)
    else:
        ax.text(0.5, 0.5, "no pair of distinct nearby frames", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel("||Δx|| / ||Δz||  (nearby frames)")
    ax.set_ylabel("pairs")
    ax.set_title(f"(a) A1 sensitivity, {a1['pairs']} pairs", fontsize=9)


def _geometry_panel(ax: Any, dz: np.ndarray, dx: np.ndarray, a2: dict[str, Any]) -> None:
    ax.scatter(dz, dx, s=3, alpha=0.4, color="C1", linewidths=0)
    ax.set_xlabel("||z_i - z_j||")
    ax.set_ylabel("||x_i - x_j||")
    rho = f"Spearman {a2['spearman']:.3f}, Pearson {a2['pearson']:.3f}" if _finite(a2["spearman"]) else "undefined"
    ax.set_title(f"(b) A2 geometry, {a2['pairs']} pairs: {rho}", fontsize=9)


def _alignment_panel(ax: Any, a4: dict[str, Any]) -> None:
    ax.set_title("(c) A4 partial alignment", fontsize=9)
    blocks = [b for b in ("z_s", "z_c") if a4.get(f"{b}_dims")]
    if not blocks:
        ax.text(0.5, 0.5, "no z^s / z^c split in this model", ha="center", va="center", transform=ax.transAxes)
        return
    total = [a4[f"{b}_r2"] if _finite(a4[f"{b}_r2"]) else 0.0 for b in blocks]
    ax.bar(range(len(blocks)), total, width=0.6, color=["C2", "C7"][: len(blocks)])
    for i, b in enumerate(blocks):  # the per-dim R², the paper's efficiency comparison, on each bar
        ax.annotate(f"{a4[f'{b}_r2_per_dim']:.3g} / dim", (i, total[i]), ha="center",
                    va="bottom" if total[i] >= 0 else "top", fontsize=8)
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xticks(range(len(blocks)), [f"{b.replace('_', '^')} ({a4[f'{b}_dims']} dims)" for b in blocks])
    ax.set_ylabel("R² to proprio (5 folds by episode)")


def assumption_checks(path: Path, a1: dict[str, Any], ratios: np.ndarray, a2: dict[str, Any],
                      distances: tuple[np.ndarray, np.ndarray], a4: dict[str, Any]) -> Path:
    """The three panels of the paper's assumption-check figure, from :mod:`tcwm_gym.evaluation.checks`."""
    fig = new_figure(13.0, 3.6)
    _sensitivity_panel(fig.add_subplot(1, 3, 1), np.asarray(ratios), a1)
    _geometry_panel(fig.add_subplot(1, 3, 2), *distances, a2)
    _alignment_panel(fig.add_subplot(1, 3, 3), a4)
    fig.subplots_adjust(left=0.05, right=0.95, bottom=0.15, top=0.9, wspace=0.45)
    return save_figure(fig, path)


def robustness(path: Path, result: dict[str, Any]) -> Path:
    """Example inputs and the per-horizon metrics of :func:`~tcwm_gym.evaluation.robustness.robustness_check`."""
    conds = list(result["conditions"])
    examples = result.get("examples", {})
    fig = new_figure(3.0 * 3 + 1.4 * len(conds), 3.2)
    width = 1.4 * len(conds) + 9.0
    for c, cond in enumerate(conds):  # the same input frame under each condition
        ax = fig.add_axes((0.01 + c * 1.4 / width, 0.2, 1.3 / width, 0.6))
        if cond in examples:
            ax.imshow(examples[cond], interpolation="nearest")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(cond, fontsize=8)
    left = 1.4 * len(conds) / width
    panels = (("ssim", "decoded-image SSIM"), ("latent_nmse", "latent NMSE"), ("proprio_r2", "proprio R² (pred.)"))
    for p, (key, label) in enumerate(panels):
        ax = fig.add_axes((left + 0.045 + p * 3.0 / width, 0.16, 2.2 / width, 0.72))
        for cond in conds:
            vals = np.asarray(result["conditions"][cond][key], dtype=np.float64)
            ax.plot(np.arange(1, len(vals) + 1), vals, "o-", ms=3, label=cond)
        ax.set_xlabel("horizon (model steps)", fontsize=8)
        ax.set_title(label, fontsize=9)
        ax.tick_params(labelsize=7)
        if p == 0:
            ax.legend(fontsize=7)
    return save_figure(fig, path)
