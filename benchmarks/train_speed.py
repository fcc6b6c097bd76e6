"""Training speed: optimiser steps/s per profile, method and thread count, and time to a held-out NMSE.

Usage::

    python -m benchmarks.train_speed [--task wall] [--target 0.10] [--skip-curves] [--quiet-wait 180]

Two measurements, both on the task's default dataset and token cache:

* ``step_time`` rows: mean wall time of one optimiser step (batch 64, collation included) of
  every (profile, method) at 1 and 2 torch threads, after warm-up steps; each is timed after the
  quiet-machine guard (``benchmarks.quiet``) has waited for other load to settle.
* ``time_to_nmse`` rows: a full training run per schedule in :data:`SCHEDULES`, validated
  every ``--val-every`` steps; the row records the first step (and the training minutes) at
  which the held-out one-step latent NMSE (``nmse_h1`` of ``log.csv``) reaches ``--target``.
  Both schedules train the same model on the same data, so their step costs are the same and
  the ratio of steps-to-target is the speed-up independent of machine load; minutes are also
  given, with the load average, because that is what a user waits.

A finished row is kept under ``results/train_speed_runs/`` and skipped on a re-run; an
interrupted training run resumes. Outputs ``results/train_speed.{csv,md}`` and
``train_speed.png`` (held-out NMSE against step for each schedule).
"""

from __future__ import annotations

import argparse
import csv
import logging
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import RESULTS, QuietGuard, add_quiet_args, keep_row, kept_row, kept_rows, stamp, write_results

SCHEDULES: dict[str, dict[str, Any]] = {
    # The trainer before the step budget existed: 12 epochs capped at one pass gave 4 920 steps on
    # 400 Wall episodes at the old default LR 5e-4 with the elementwise L1 on g_phi.
    "before": {"train": {"lr": 5e-4, "steps": 4920}, "model": {"zs_select": "l1", "l1_g": 1e-3}},
    # The shipped recipe: 3 000 steps at peak LR 2e-3, group-sparse z^s.
    "recipe": {"train": {"lr": 2e-3, "steps": 3000}, "model": {}},
}
"""Schedules compared by the time-to-NMSE rows (same data, model size, batch and seed)."""

METHODS = {"tcwm": {}, "dinowm": {"method": "dinowm"}}


def step_time(data: Path, cache: Path, profile: str, method: str, threads: int, frameskip: int,
              steps: int = 20, warmup: int = 3) -> float:
    """Mean seconds per optimiser step (batch collation included) after ``warmup`` steps."""
    import tempfile

    import torch

    from tcwm_gym.world_model.config import get_profile
    from tcwm_gym.world_model.train import TrainConfig, Trainer

    torch.set_num_threads(threads)
    with tempfile.TemporaryDirectory() as tmp:
        cfg = TrainConfig(dataset=str(data), cache=str(cache), out=tmp, steps=steps + warmup, threads=threads)
        trainer = Trainer(cfg, get_profile(profile, frameskip=frameskip, **METHODS[method]))
        batches = trainer.train_windows.batches(cfg.batch_size, np.random.default_rng(0))
        for _ in range(warmup):
            trainer._optimise(next(batches))
        t0 = time.perf_counter()
        for _ in range(steps):
            trainer._optimise(next(batches))
        return (time.perf_counter() - t0) / steps


def curve(log_csv: Path) -> list[tuple[int, float, float]]:
    """``(step, minutes, nmse_h1)`` of the validation rows of a training log."""
    with log_csv.open(newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r["split"] == "val" and r.get("nmse_h1")]
    return [(int(r["step"]), float(r["minutes"]), float(r["nmse_h1"])) for r in rows]


def first_below(points: list[tuple[int, float, float]], target: float) -> tuple[float, float]:
    """``(step, minutes)`` of the first validation at or below ``target``; NaNs when never reached."""
    for step, minutes, nmse in points:
        if nmse <= target:
            return float(step), minutes
    return float("nan"), float("nan")


def time_to_nmse(name: str, data: Path, cache: Path, work: Path, args: argparse.Namespace) -> dict[str, Any]:
    """Train with schedule ``name`` (resuming) and report when held-out NMSE h=1 first reaches the target."""
    from tcwm_gym.defaults import RECIPES
    from tcwm_gym.world_model.train import TrainConfig, train

    sched = SCHEDULES[name]
    out = work / f"{args.task}-{name}"
    cfg = TrainConfig(dataset=str(data), cache=str(cache), out=str(out), seed=args.seed, val_every=args.val_every,
                      threads=1, vis_steps=0, resume=(out / "train_state.pt").exists(), **sched["train"])
    summary = train(cfg, {"frameskip": RECIPES[args.task].frameskip, **sched["model"]}, progress=False)
    points = curve(out / "log.csv")
    step, minutes = first_below(points, args.target)
    return {"kind": "time_to_nmse", "task": args.task, "schedule": name, "profile": "cpu", "method": "tcwm",
            "threads": 1, "target": args.target, "steps_to_target": step, "minutes_to_target": minutes,
            "final_nmse_h1": points[-1][2], "steps": int(summary["step"]), "minutes": round(summary["minutes"], 2),
            "s_per_step": summary["minutes"] * 60 / max(1, summary["step"]),
            "curve": [[s, round(m, 3), round(v, 5)] for s, m, v in points],
            **stamp(args.seed, **sched["train"], **sched["model"], val_every=args.val_every, batch=64)}


def plot(rows: list[dict[str, Any]], path: Path, target: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.4))
    for r in rows:
        if r["kind"] == "time_to_nmse" and r.get("curve"):
            s, _, v = zip(*r["curve"])
            ax.plot(s, v, "o-", ms=3, label=f"{r['schedule']} ({r['settings']})")
    ax.axhline(target, color="k", lw=0.8, ls="--")
    ax.set_yscale("log")
    ax.set_xlabel("optimiser step")
    ax.set_ylabel("held-out latent NMSE, h=1")
    ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="wall", help="task whose default dataset is used")
    p.add_argument("--target", type=float, default=0.10, help="held-out latent NMSE h=1 to reach")
    p.add_argument("--val-every", type=int, default=100, help="validation interval of the curve runs")
    p.add_argument("--seed", type=int, default=0, help="seed of the split, init and batch order")
    p.add_argument("--profiles", nargs="+", default=["cpu", "paper"], help="model profiles timed")
    p.add_argument("--skip-curves", action="store_true", help="only the step-time rows")
    p.add_argument("--work-dir", default="runs/bench-train-speed", help="training runs (not committed)")
    p.add_argument("--data-dir", default="runs/defaults", help="datasets, shared with `tcwm build-default`")
    add_quiet_args(p)
    args = p.parse_args()
    guard = QuietGuard.from_args(args)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from tcwm_gym.defaults import RECIPES, prepare_default_data

    data, cache = prepare_default_data(args.task, args.data_dir, args.seed)
    for profile in args.profiles:
        for method in METHODS:
            for threads in (1, 2):
                key = f"step-{args.task}-{profile}-{method}-t{threads}"
                if kept_row("train_speed", key) is None:
                    with guard.section(threads) as timing:
                        sec = step_time(data, cache, profile, method, threads, RECIPES[args.task].frameskip,
                                        steps=20 if profile == "cpu" else 5)
                    keep_row("train_speed", key, {"kind": "step_time", "task": args.task, "profile": profile,
                                                  "method": method, "threads": threads, "s_per_step": sec,
                                                  "steps_per_s": 1 / sec, **stamp(args.seed, batch=64), **timing})
    if not args.skip_curves:
        for name in SCHEDULES:
            key = f"nmse-{args.task}-{name}-t{args.target}"
            if kept_row("train_speed", key) is None:
                keep_row("train_speed", key, time_to_nmse(name, data, cache, Path(args.work_dir), args))
    rows = kept_rows("train_speed", order=lambda r: (r["kind"], r["task"], r.get("schedule", ""),
                                                      r["profile"], r["method"], r["threads"]))
    cols = ["kind", "task", "profile", "method", "threads", "schedule", "s_per_step", "steps_per_s", "target",
            "steps_to_target", "minutes_to_target", "final_nmse_h1", "steps", "loaded", "load1", "load1_end",
            "machine", "seed", "commit", "settings"]
    write_results("train_speed", rows, "Training speed (cpu profile unless stated, batch 64)", columns=cols,
                  notes="step_time: seconds per optimiser step incl. batch collation. time_to_nmse: first validation "
                        "(every --val-every steps) whose held-out latent NMSE h=1 is <= target; same model, data and "
                        "batch for every schedule, so steps_to_target ratios do not depend on machine load. "
                        "time_to_nmse: load1 is the 1-min load average when the row was written (> 1.5: timings "
                        "inflated).")
    plot(rows, RESULTS / "train_speed.png", args.target)


if __name__ == "__main__":
    main()
