"""World-model quality: TC-WM vs DINO-WM vs RP vs the loss ablations, same data and budget.

Usage::

    python -m benchmarks.world_model [--tasks wall reacher lift] [--seeds 0 1 2] [--steps 3000]
        [--quiet-wait 180]

For every (task, variant, seed) it trains one model on the same dataset and token cache
with the same optimiser-step budget (the recipe's learning rate and batch), evaluates it on
the held-out episodes (``tcwm_gym.evaluation.evaluate``) and writes one row with the steps
actually done; its ``train_s`` is timed after the quiet-machine guard (``benchmarks.quiet``)
has waited for other load to settle. Finished rows are kept per budget and skipped when the
script is re-run, and an interrupted training resumes, so the benchmark can be stopped at any
time. Outputs:
``benchmarks/results/world_model.{csv,md}`` (per run), ``world_model_summary.{csv,md}``
(mean ± std over seeds) and ``world_model.png``.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
from pathlib import Path

import numpy as np
from tcwm_gym.atomic import exclusive_lock, write_text_atomic

from benchmarks.common import (RESULTS, QuietGuard, add_quiet_args, group_rows, keep_row, kept_row, kept_rows, mean_std,
                               rank, stamp, write_results)

VARIANTS: dict[str, dict] = {
    "tcwm": {},
    "dinowm": {"method": "dinowm"},
    "rp": {"projector": "random"},
    "no_rec": {"use_rec": False},
    "no_align": {"use_align": False},
    "no_sdyn": {"use_sdyn": False},
    "muzero": {"method": "muzero"},
    "mlp": {"projector": "mlp"},
    "ds8": {"d_s": 8},
    "ds32": {"d_s": 32},
}
"""Variants: the method, the baselines and the paper's ablations (the cpu profile's d_s is 16)."""


GRID_POLICY = {"reacher": "expert"}
"""Behaviour policies the grid keeps where the shipped recipe changed after its rows were measured:
Reacher's seeds 0 and 1 were trained on the noisy SAC expert's data, so its later seeds and variants
use the same data (the shipped Reacher recipe now collects uniform random actions)."""


def prepare(task: str, data_dir: Path, seed: int = 0) -> tuple[Path, Path]:
    """The task's default dataset and token cache (shared with `tcwm build-default`)."""
    from tcwm_gym.defaults import prepare_default_data

    if task in GRID_POLICY:  # its own folder: `tcwm build-default` collects the recipe's policy in data_dir
        return prepare_default_data(task, data_dir / GRID_POLICY[task], seed, policy=GRID_POLICY[task])
    return prepare_default_data(task, data_dir, seed)


def row_key(task: str, variant: str, seed: int, steps: int) -> str:
    """The kept-row key of one grid cell."""
    return f"{task}-{variant}-s{seed}-n{steps}"


def pending(task: str, variants: list[str], seeds: list[int], steps: int) -> list[tuple[str, int]]:
    """The (variant, seed) cells of ``task`` with no kept row at ``steps``."""
    return [(v, s) for s in seeds for v in variants if kept_row("world_model", row_key(task, v, s, steps)) is None]


def run_one(task: str, variant: str, seed: int, data: Path, cache: Path, run_dir: Path, args) -> dict | None:
    """Train + evaluate one model; reuses a finished run's metrics.

    Returns None when another process holds the row's run folder (two grid processes may run
    side by side over overlapping rows; each row is trained by one of them).
    """
    out = run_dir / task / f"{variant}-s{seed}"
    done = out / "bench.json"
    key = row_key(task, variant, seed, args.steps)
    if (row := _finished(key, done)) is not None:
        return row
    with exclusive_lock(out) as mine:
        if not mine:  # another grid process is training this row: leave it to that one
            logging.warning("%s is being trained by another process; skipped", out)
            return None
        # that process may have finished the row while this one waited for its turn
        if (row := _finished(key, done)) is not None:
            return row
        row = _train_and_evaluate(task, variant, seed, data, cache, out, args)
        write_text_atomic(done, json.dumps(row))  # a kill mid-write leaves no half row to read back
        keep_row("world_model", key, row)
        return row


def _finished(key: str, done: Path) -> dict | None:
    """A finished row: kept under results/ (so a later run on another machine continues the grid
    instead of recomputing it), or in its run folder."""
    if (row := kept_row("world_model", key)) is not None:
        return row
    return json.loads(done.read_text()) if done.exists() else None


def _train_and_evaluate(task: str, variant: str, seed: int, data: Path, cache: Path, out: Path, args) -> dict:
    """Train one grid cell (resuming its run folder) and evaluate it on held-out episodes: its row."""
    from tcwm_gym.defaults import RECIPES
    from tcwm_gym.evaluation.evaluate import evaluate
    from tcwm_gym.world_model.train import TrainConfig, train

    recipe = RECIPES[task]
    cfg = TrainConfig(dataset=str(data), cache=str(cache), out=str(out), seed=seed, steps=args.steps,
                      lr=recipe.lr, batch_size=recipe.batch_size, threads=1, vis_steps=args.vis_steps,
                      resume=(out / "train_state.pt").exists())
    with QuietGuard.from_args(args).section(threads=1) as timing:
        summary = train(cfg, {**recipe.model_overrides(), **VARIANTS[variant]}, progress=False)
    # The trainer's own clock, summed over resumed segments and without the visual decoder, so an
    # interrupted and resumed run reports its whole training time.
    train_s = summary["minutes"] * 60
    m = evaluate(out / "best.safetensors", data, cache=cache, out_dir=out / "eval", horizons=10, progress=False,
                 seed=seed)
    r = m["rollout"]

    def at(h: int, arr: list) -> float:
        return float(arr[h - 1]) if len(arr) >= h and arr[h - 1] is not None else float("nan")

    row = {"task": task, "variant": variant, "seed": seed,
           "nmse_h1": at(1, r["latent_nmse"]), "nmse_h5": at(5, r["latent_nmse"]), "nmse_h10": at(10, r["latent_nmse"]),
           "state_r2_h1": at(1, r["state_r2"]["proprio"]), "state_r2_h5": at(5, r["state_r2"]["proprio"]),
           "state_r2_h10": at(10, r["state_r2"]["proprio"])}
    for g, v in m["probes"]["train_to_val"]["z"].items():
        row[f"probe_r2_{g}"] = float(v["r2"])
    a4 = m["summary"]["a4_partial_alignment"]
    row.update(effective_rank=float(m["latent"]["effective_rank"]), zs_dims=len(m["task_dims"]),
               a4_zs_r2=a4["z_s_r2"], a4_zc_r2=a4["z_c_r2"], a4_zs_r2_per_dim=a4["z_s_r2_per_dim"],
               a4_zc_r2_per_dim=a4["z_c_r2_per_dim"], train_s=train_s, params=int(summary["params"]),
               budget=args.steps, steps=int(summary["step"]), schedule_cut=bool(summary["schedule_cut"]),
               **{**stamp(seed, steps=int(summary["step"]), lr=recipe.lr, batch=recipe.batch_size, profile="cpu",
                          threads=1), **timing})  # the guard's load columns (start and end of training) win
    return row


def row_order(row: dict) -> tuple:
    """Table order: task (registry order), budget, variant (VARIANTS order), seed."""
    from tcwm_gym.tasks import TASKS

    return rank(row["task"], list(TASKS)), row["budget"], rank(row["variant"], list(VARIANTS)), row["seed"]


def summarise(rows: list[dict]) -> list[dict]:
    """Mean ± std over seeds per (task, variant)."""
    keys = [k for k in rows[0] if k.startswith(("nmse", "state_r2", "probe_r2", "effective_rank", "zs_dims", "a4_",
                                                 "train_s"))]
    out = []
    for (task, budget, variant), sel in group_rows(rows, "task", "budget", "variant").items():
        row = {"task": task, "budget": budget, "variant": variant, "seeds": len(sel), "params": sel[0]["params"],
               "max_load1": max(r.get("load1", float("nan")) for r in sel),
               "loaded_runs": sum(bool(r.get("loaded")) for r in sel)}
        row.update({k: mean_std((r.get(k, np.nan) for r in sel), digits=3) for k in keys})
        out.append(row)
    return out


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = list(dict.fromkeys(r["task"] for r in rows))
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    fig, axes = plt.subplots(1, len(tasks), figsize=(4 * len(tasks), 3.2), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        for j, v in enumerate(variants):
            vals = [r["nmse_h5"] for r in rows if r["task"] == task and r["variant"] == v]
            if vals:
                ax.bar(j, np.nanmean(vals), yerr=np.nanstd(vals), color=f"C{j}", capsize=3)
        ax.set_xticks(range(len(variants)), variants, rotation=45, ha="right")
        ax.set_title(f"{task}: latent NMSE @ h=5 (held-out)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=["wall", "reacher", "lift"], help="one task per family")
    p.add_argument("--variants", nargs="+", default=[v for v in VARIANTS if v != "muzero"], help="methods / ablations")
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1], help="training seeds")
    p.add_argument("--steps", type=int, default=3000, help="optimiser steps per run (same for every variant)")
    p.add_argument("--vis-steps", type=int, default=100, help="visual decoder steps (for SSIM)")
    p.add_argument("--work-dir", default="runs/bench-wm", help="benchmark runs (not committed)")
    p.add_argument("--data-dir", default="runs/defaults", help="datasets, shared with `tcwm build-default`")
    add_quiet_args(p)
    args = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    work = Path(args.work_dir)
    # Only tasks with a row left to run need their dataset, and each is prepared when its turn
    # comes: collecting and embedding one is tens of minutes, which should not delay the rows
    # of a task whose data is already there.
    todo = [t for t in args.tasks if pending(t, args.variants, args.seeds, args.steps)]
    rows: list[dict] = []
    for task in todo:
        data, cache = prepare(task, Path(args.data_dir))  # waits while another process collects it
        for seed in args.seeds:
            for v in args.variants:
                if (row := run_one(task, v, seed, data, cache, work / "runs", args)) is None:
                    continue
                rows.append(row)
                logging.info("%s", {k: row[k] for k in ("task", "variant", "seed", "nmse_h1", "nmse_h5")})
                _write(kept_rows("world_model", order=row_order))  # every kept row, current after each run


def _write(rows: list[dict]) -> None:
    write_results("world_model", rows, "World-model quality (held-out episodes)",
                  notes="Same dataset, token cache (efficientnet-lite0 stride32, 128 px) and step budget per row. "
                        "nmse = latent MSE / target-latent variance of open-loop rollouts at horizon h (model steps); "
                        "state_r2 = R² of a ridge probe fitted on encoded training latents, applied to predicted "
                        "validation latents; probe_r2 = train->val ridge probe from the encoded pooled latent.")
    write_results("world_model_summary", summarise(rows), "World-model quality, mean ± std over seeds")
    plot(rows, RESULTS / "world_model.png")

if __name__ == "__main__":
    main()
