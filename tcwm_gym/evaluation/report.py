"""The files ``tcwm eval`` writes: CSV tables, PNG figures and, last, ``metrics.json``.

``metrics.json`` holds everything (NaN is written as ``null``, so any JSON reader takes it);
``rollout.csv`` one row per horizon, ``probes.csv`` one row per (protocol, features, target),
``robustness.csv`` (with ``--robustness``) one row per (condition, horizon), ``proprio_dims.csv``
one row per proprio dimension (:mod:`tcwm_gym.evaluation.proprio_dims`). Every file is
written atomically (temp file + rename), ``metrics.json`` after all the others, so its
presence means the evaluation finished.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tcwm_gym.atomic import write_text_atomic
from tcwm_gym.evaluation import check_figures
from tcwm_gym.evaluation import figures as figs
from tcwm_gym.evaluation.proprio_dims import dim_rows
from tcwm_gym.evaluation.rollout import ValidationPass

__all__ = ["FigureInputs", "write_outputs", "plain", "csv_text"]


@dataclass
class FigureInputs:
    """Arrays the figures need beyond ``metrics`` (too large for ``metrics.json``)."""

    val: ValidationPass
    strip: list[int]
    z_val: np.ndarray
    task_dims: np.ndarray
    log_csv: Path
    a1_ratios: np.ndarray
    a2_distances: tuple[np.ndarray, np.ndarray]
    robustness: dict[str, Any] | None = None


def csv_text(rows: list[dict[str, Any]]) -> str:
    """Rows as CSV text (the header from the first row's keys)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]) if rows else [])
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def _rollout_rows(r: dict[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for h in range(len(r["horizon"])):
        row = {k: r[k][h] for k in ("horizon", "env_steps", "n_windows", "latent_nmse", "latent_nmse_copy_last")}
        for g in r["state_r2"]:
            row[f"r2_{g}"], row[f"rmse_{g}"] = r["state_r2"][g][h], r["state_rmse"][g][h]
        rows.append({**row, **{k: r[k][h] for k in ("ssim", "psnr", "ssim_ceiling", "psnr_ceiling")}})
    return rows


def _probe_rows(probes: dict[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for proto in ("train_to_val", "cv5_by_episode"):
        for feat, groups in probes[proto].items():
            for g, s in groups.items():
                rows.append({"protocol": proto, "features": feat, "target": g, "r2": s["r2"],
                             "r2_std": s.get("r2_std", float("nan")), "rmse": s["rmse"], "dims": s["dims"]})
    return rows


def _robustness_rows(rob: dict[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for cond, table in rob["conditions"].items():
        for h in range(len(table["n_windows"])):
            rows.append({"condition": cond, "horizon": h + 1,
                         **{k: table[k][h] for k in ("n_windows", "latent_nmse", "ssim", "proprio_r2")}})
    return rows


def write_outputs(out: Path, m: dict[str, Any], fig: FigureInputs | None) -> dict[str, str]:
    """Write the CSVs, the figures (unless ``fig`` is None) and, last, ``metrics.json``; returns the paths."""
    out.mkdir(parents=True, exist_ok=True)
    files = {"rollout_csv": out / "rollout.csv", "probes_csv": out / "probes.csv"}
    write_text_atomic(files["rollout_csv"], csv_text(_rollout_rows(m["rollout"])))
    write_text_atomic(files["probes_csv"], csv_text(_probe_rows(m["probes"])))
    if m.get("proprio_dims"):
        files["proprio_dims_csv"] = out / "proprio_dims.csv"
        write_text_atomic(files["proprio_dims_csv"], csv_text(dim_rows(m["proprio_dims"])))
    if m.get("robustness"):
        files["robustness_csv"] = out / "robustness.csv"
        write_text_atomic(files["robustness_csv"], csv_text(_robustness_rows(m["robustness"])))
    if fig is not None:
        files.update(_write_figures(out, m, fig))
    files["metrics_json"] = out / "metrics.json"
    m["files"] = {k: str(v) for k, v in files.items()}
    write_text_atomic(files["metrics_json"], json.dumps(plain(m, nan_as_none=True), indent=2, allow_nan=False))
    return m["files"]


def _write_figures(out: Path, m: dict[str, Any], fig: FigureInputs) -> dict[str, Path]:
    val, r = fig.val, m["rollout"]
    labels = ["t0 (recon)" if val.decode else "t0"] + [f"+{h}" for h in range(1, m["horizons"] + 1)]
    shots = [val.strip[w] for w in fig.strip if w in val.strip]
    files = {"rollout_strip": figs.rollout_strip(out / "rollout_strip.png", [s[0] for s in shots],
                                                 [s[1] for s in shots], labels),
             "rollout_error": figs.rollout_error(out / "rollout_error.png", r),
             "latent_std": figs.latent_std(out / "latent_std.png", fig.z_val.std(axis=0), fig.task_dims)}
    c = m["checks"]
    files["assumption_checks"] = check_figures.assumption_checks(
        out / "assumption_checks.png", c["a1_sensitivity"], fig.a1_ratios, c["a2_geometry"], fig.a2_distances,
        c["a4_partial_alignment"])
    if fig.robustness is not None:
        files["robustness"] = check_figures.robustness(out / "robustness.png", fig.robustness)
    if m.get("proprio_dims"):
        files["proprio_dims"] = figs.proprio_dims(out / "proprio_dims.png", m["proprio_dims"])
    curves = figs.training_curves(out / "training_curves.png", fig.log_csv)
    if curves is not None:
        files["training_curves"] = curves
    return files


def plain(x: Any, nan_as_none: bool = False) -> Any:
    """JSON-friendly copy: numpy scalars/arrays to Python, NaN/inf to None when ``nan_as_none``."""
    if isinstance(x, dict):
        return {str(k): plain(v, nan_as_none) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [plain(v, nan_as_none) for v in (x.tolist() if isinstance(x, np.ndarray) else x)]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        return None if nan_as_none and not math.isfinite(v) else v
    return x
