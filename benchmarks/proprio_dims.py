"""Proprio R² of the shipped checkpoints dimension by dimension: what the headline mean hides.

Usage::

    python -m benchmarks.proprio_dims [--tasks pusht can hopper] [--dir CHECKPOINTS] [--out runs/proprio_dims]

Each shipped checkpoint (``tcwm_gym/assets/checkpoints/<task>.safetensors``) is evaluated by
``tcwm eval`` (:func:`tcwm_gym.evaluation.evaluate.evaluate`, seed 0, horizons 1..10) on the
held-out episodes of the dataset named in its header (``runs/defaults/<task>/<task>.h5`` after
``tcwm build-default``), into ``<out>/<task>/eval`` (``proprio_dims.png`` / ``.csv`` there).
One row per task keeps the headline (uniform mean over dims, the number the world-model targets
are judged on), the median over dims, and the three worst dims at h = 1 with their R² at h = 1 /
h = 5, their ceiling from the encoded latent and their held-out spread; the kept row also holds
every dim (``results/proprio_dims_runs/<task>.json``). A task whose dataset is not on this
machine is skipped with a log line.
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path
from typing import Any

from benchmarks.common import keep_row, kept_rows, stamp, write_results

NAME = "proprio_dims"
COLUMNS = ["task", "proprio_dim", "mean_h1", "mean_h5", "median_h1", "median_h5", "median_encoded",
           "worst_h1", "worst2_h1", "worst3_h1", "checkpoint_sha", "eval_minutes", "machine", "load1", "seed", "commit"]
log = logging.getLogger(__name__)


def _worst(t: dict[str, Any], k: int) -> str:
    """``name: R² h1 / h5 (encoded; held-out std)`` of the k-th worst dim at h = 1."""
    if len(t["worst_h1"]) <= k:
        return ""
    i = t["worst_h1"][k]["dim"]
    h5 = t.get("predicted_r2_h5", [float("nan")] * len(t["names"]))[i]
    return (f"{t['names'][i]}: {t['predicted_r2_h1'][i]:.3f} / {h5:.3f} "
            f"(enc {t['encoded_r2'][i]:.3f}; std {t['heldout_std'][i]:.3g})")


def row_of(task: str, metrics: dict[str, Any], sha: str, minutes: float) -> dict[str, Any]:
    """One table row (plus every dim under ``dims``) from a finished evaluation's metrics."""
    t, s = metrics["proprio_dims"], metrics["summary"]
    return {"task": task, "proprio_dim": len(t["names"]), "mean_h1": s["state_r2_proprio_h1"],
            "mean_h5": s["state_r2_proprio_h5"], "median_h1": t["median_h1"], "median_h5": t.get("median_h5"),
            "median_encoded": t["median_encoded"], "worst_h1": _worst(t, 0), "worst2_h1": _worst(t, 1),
            "worst3_h1": _worst(t, 2), "checkpoint_sha": sha, "eval_minutes": round(minutes, 2),
            **stamp(0, horizons=10, max_windows=256, probe_frames=20000), "dims": t}


def main() -> None:
    import time

    from tcwm_gym.evaluation.evaluate import evaluate
    from tcwm_gym.encoders.base import sha256_prefix
    from tcwm_gym.tasks import TASKS
    from tcwm_gym.world_model.checkpoint import read_header

    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="*", default=list(TASKS))
    p.add_argument("--dir", default=None, help="checkpoint folder (default: the package's assets/checkpoints)")
    p.add_argument("--out", default="runs/proprio_dims", help="evaluation folders")
    args = p.parse_args()
    folder = Path(args.dir) if args.dir else Path(__file__).resolve().parent.parent / "tcwm_gym/assets/checkpoints"
    for task in args.tasks:
        ckpt = folder / f"{task}.safetensors"
        if not ckpt.exists():
            log.info("%s: no shipped checkpoint, skipped", task)
            continue
        sha = sha256_prefix(ckpt, 12)
        old = [r for r in kept_rows(NAME) if r["task"] == task]
        if old and old[0]["checkpoint_sha"] == sha:
            log.info("%s: kept row is of this checkpoint, skipped", task)
            continue
        dataset = Path(read_header(ckpt)["train"]["dataset"])
        if not dataset.exists():
            log.info("%s: dataset %s is not here (run `tcwm build-default %s`), skipped", task, dataset, task)
            continue
        t0 = time.perf_counter()
        m = evaluate(ckpt, dataset, out_dir=Path(args.out) / task / "eval", seed=0, progress=True)
        keep_row(NAME, task, row_of(task, m, sha, (time.perf_counter() - t0) / 60))
    rows = sorted(kept_rows(NAME), key=lambda r: list(TASKS).index(r["task"]))
    write_results(NAME, rows, "Proprio R² of the shipped checkpoints, dimension by dimension (held-out episodes)",
                  columns=COLUMNS,
                  notes="mean = the headline R² (uniform over dims; what the world-model targets judge) of the "
                        "proprio probe fitted on encoded training latents and applied to latents predicted h model "
                        "steps ahead; median = its median over dims; median_encoded = the same probe on the encoded "
                        "held-out latent (the ceiling); worst = the three dims with the lowest R² at h = 1: "
                        "`name: R² h1 / h5 (enc = encoded ceiling; std = held-out std of that dim, in its units)`. "
                        "Every dim of every task is in `proprio_dims_runs/<task>.json`.")
    print(json.dumps([{k: r[k] for k in ("task", "mean_h1", "median_h1", "worst_h1")} for r in rows], indent=1))


if __name__ == "__main__":
    main()
