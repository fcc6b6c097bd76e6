"""``benchmarks.planning --time-plans``: the cost of one CEM plan, TC-WM beside DINO-WM, in one process.

For each task and model seed both world models are loaded into this process, both planning
envs are put at the same start and goal (the first env's strict start/goal for episode
seed 99, copied into the other), and one CEM plan is built for each model in turn, with the
same settings and the same sampling noise, ``repeats`` times (after one untimed warm-up plan
each; the order flips every repeat so a drift in machine load hits both alike). A row per
method gives the median and quartiles of its plan times and ``ratio_to_dinowm``, its median
over DINO-WM's median from the same pairs: the claim "one TC-WM plan costs <= 1/5 of a
DINO-WM plan at equal settings" reads ``ratio_to_dinowm <= 0.2`` on the TC-WM row.

Settings: ``--samples`` / ``--topk`` / ``--iterations`` / ``--horizon``, default DINO-WM's
300 / 30 / 10 / 5; proprio weight 0 (so both models run the same cost); 1 torch thread.
Outputs ``results/planning_timing.{csv,md}`` from the rows kept in ``planning_timing_runs/``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import QuietGuard, group_rows, keep_row, kept_row, kept_rows, rank, stamp, write_results
from benchmarks.planning import EPISODE_SEED, checkpoint, model_identity, settings_id

__all__ = ["TIMED", "timing_settings", "time_plans", "timing_rows", "run_timing"]

TIMED = ("tcwm", "dinowm")
"""The two world models timed against each other; the ratio is to the last one."""


def timing_settings(args: argparse.Namespace) -> dict[str, int]:
    """The CEM settings both models plan with (DINO-WM's where an option is unset)."""
    from agents.protocols import DINOWM, GOAL_H

    return {"samples": args.samples or DINOWM["samples"], "topk": args.topk or DINOWM["topk"],
            "iterations": args.iterations or DINOWM["iterations"], "horizon": args.horizon or GOAL_H,
            "repeats": int(args.repeats)}


def time_plans(ckpts: dict[str, Path], settings: dict[str, int], seed: int = EPISODE_SEED
               ) -> tuple[dict[str, list[float]], dict[str, Any]]:
    """Plan times ``{method: [s, ...]}`` of one CEM plan per model, alternating, same start, goal and noise.

    Returns:
        The times and ``{method: latent_dim}`` of the models timed.
    """
    import torch

    from agents.cem import CEMAgent, CEMConfig
    from agents.common import stream_seed
    from tcwm_gym.envs.planning_env import TCWMPlanningEnv
    from tcwm_gym.world_model import load_world_model

    torch.set_num_threads(1)
    methods = list(ckpts)
    wms = {m: load_world_model(ckpts[m]) for m in methods}
    envs = {m: TCWMPlanningEnv(wms[m].task, wms[m]) for m in methods}
    first = envs[methods[0]]
    first.reset(seed=seed)
    same = {"start_state": first.task.get_state(), "goal_state": first.goal_state}
    for env in envs.values():
        env.reset(seed=seed, options=same)
    cfg = CEMConfig(horizon=settings["horizon"], samples=settings["samples"], topk=settings["topk"],
                    iterations=settings["iterations"], execute=1, alpha_proprio=0.0)
    agents = {m: CEMAgent(wms[m], cfg, rollout=envs[m].imagine) for m in methods}
    times: dict[str, list[float]] = {m: [] for m in methods}
    for r in range(-1, settings["repeats"]):  # r = -1: the untimed warm-up
        for m in (methods if r % 2 == 0 else methods[::-1]):
            agents[m].reset(seed=stream_seed(seed, r + 1))  # the same noise for both models
            env = envs[m]
            t0 = time.perf_counter()
            agents[m].plan(env.current_latent(), env.goal_latent(), goal_proprio=env.goal_proprio)
            if r >= 0:
                times[m].append(time.perf_counter() - t0)
    for env in envs.values():
        env.close()
    return times, {m: int(wms[m].latent_dim) for m in methods}


def timing_rows(task: str, seed: int, args: argparse.Namespace) -> list[dict[str, Any]]:
    """The rows of one (task, model seed) pair, measured now or kept from an earlier run on the same models."""
    settings = timing_settings(args)
    sid = settings_id({"schema": 1, **settings})
    ckpts = {m: checkpoint(args.wm_runs, task, m, seed) for m in TIMED}
    ident = {m: model_identity(ckpts[m]) for m in TIMED}
    keys = {m: f"{task}-{m}-s{seed}-{sid}" for m in TIMED}
    kept = [kept_row("planning_timing", keys[m]) for m in TIMED]
    if all(k is not None and k.get("wm_id") == ident[m]["wm_id"] for k, m in zip(kept, TIMED)):
        return kept  # both halves of the pair still belong to these models
    with QuietGuard.from_args(args).section(threads=1) as timing:
        times, dims = time_plans(ckpts, settings)
    ref = float(np.median(times[TIMED[-1]]))
    rows = []
    for m in TIMED:
        t = np.asarray(times[m])
        row = {"task": task, "method": m, "wm_seed": seed, "settings_id": sid, **settings,
               "median_s": float(np.median(t)), "q25_s": float(np.quantile(t, 0.25)),
               "q75_s": float(np.quantile(t, 0.75)), "ratio_to_dinowm": float(np.median(t)) / ref,
               "latent_dim": dims[m], **ident[m], "load1_start": timing["load1"],
               **stamp(seed, threads=1, alpha_proprio=0, **settings), **timing}
        keep_row("planning_timing", keys[m], row)
        rows.append(row)
    return rows


COLUMNS = ["task", "method", "wm_seed", "samples", "topk", "iterations", "horizon", "repeats", "median_s", "q25_s",
           "q75_s", "ratio_to_dinowm", "latent_dim", "wm_steps", "load1_start", "load1", "load1_end", "loaded",
           "quiet_wait_s", "machine", "commit"]


def write_timing(rows: list[dict[str, Any]]) -> None:
    """``planning_timing.{csv,md}``: one row per (task, settings, seed, method)."""
    from tcwm_gym.tasks import TASKS

    rows = sorted(rows, key=lambda r: (rank(r["task"], list(TASKS)), r["settings_id"], r["wm_seed"],
                                       rank(r["method"], list(TIMED))))
    pairs = len(group_rows(rows, "task", "settings_id", "wm_seed"))
    write_results("planning_timing", rows, "Time per CEM plan, TC-WM vs DINO-WM side by side in one process",
                  notes=f"{pairs} pair(s) of models; each pair timed alternately in one process, same start, goal, "
                        "CEM settings and sampling noise, 1 torch thread; medians over `repeats` plans after one "
                        "warm-up. `ratio_to_dinowm` = this method's median / DINO-WM's median of the same pair.",
                  columns=COLUMNS)


def run_timing(args: argparse.Namespace) -> list[dict[str, Any]]:
    """Time every (task in ``--cem-tasks``, seed in ``--seeds``) pair and rewrite the timing table."""
    import logging

    out = []
    for task in args.cem_tasks:
        for seed in args.seeds:
            rows = timing_rows(task, seed, args)
            logging.info("%s s%d: %s", task, seed, {r["method"]: round(r["median_s"], 3) for r in rows})
            out += rows
            write_timing(kept_rows("planning_timing"))
    return out
