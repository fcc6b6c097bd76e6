"""Goal-reaching success: CEM (navigation, Push-T, Reacher) and LDP (Lift/Can/Square), TC-WM vs DINO-WM.

Usage::

    python -m benchmarks.planning [--cem-tasks wall pointmaze] [--ldp-tasks lift] [--seeds 0 1]
        [--episodes 10] [--samples 100 --iterations 5]

Both methods are trained by ``benchmarks.world_model`` on the same dataset, encoder and step
budget (its run folders are reused: ``runs/bench-wm/runs/<task>/<method>-s<seed>``); each is
then evaluated with the same planner budget on the same episode seeds (99 + k). Time per plan
is measured side by side in this run. Outputs ``benchmarks/results/planning.{csv,md}`` with the
published anchors (DESIGN §6) next to ours and the differences in setup stated.
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

import numpy as np

from benchmarks.common import RESULTS, group_rows, keep_row, kept_row, kept_rows, mean_std, rank, stamp, write_results

# Published numbers with their setups, shown next to ours (never mixed into our columns).
ANCHORS = {
    "pointmaze": "DINO-WM 0.98 (DINOv2 224 px, 2000 traj., 300x30 CEM on GPU)",
    "wall": "DINO-WM 0.96 (DINOv2 224 px, 1920 traj.)",
    "pusht": "DINO-WM 0.90 (DINOv2, 18.5k expert traj., 30 CEM iters)",
    "reacher": "DINO-WM 0.92 (Reach)",
    "lift": "LDP 0.69 / DP 0.60 (robomimic PH demos)",
    "can": "LDP 0.70 / DP 0.63",
    "square": "LDP 0.46 / DP 0.48",
}


def _plan(task: str, method: str, seed: int, planner: str, args: argparse.Namespace) -> dict:
    from agents.plan_eval import PlanEvalConfig, run_plan_eval

    budget = _budget(planner, args)
    key = f"{task}-{planner}-{method}-s{seed}-{budget}"
    if (row := kept_row("planning", key)) is not None:
        return row
    # The random baseline acts in the TC-WM env of the same seed (its latents only feed the
    # reported latent distance); success is the simulator's own test either way.
    random = method == "random"
    run = Path(args.wm_runs) / task / f"{'tcwm' if random else method}-s{seed}"
    ckpt = run / "best.safetensors"
    if not ckpt.exists():
        raise FileNotFoundError(f"{ckpt} missing: run `python -m benchmarks.world_model --tasks {task} "
                                f"--variants {method} --seeds {seed}` first")
    out = run / (f"plan-random-{budget}" if random else f"plan-{budget}")
    if (out / "summary.json").exists():
        s = json.loads((out / "summary.json").read_text())
    else:
        ldp_dir = None
        if planner == "ldp" and not random:
            ldp_dir = _train_ldp(task, ckpt, run, args)
        cfg = PlanEvalConfig(checkpoint=str(ckpt), planner="random" if random else planner, episodes=args.episodes,
                             seed=99,
                             samples=args.samples, topk=max(2, args.samples // 10), iterations=args.iterations,
                             max_replans=args.max_replans, max_steps=args.max_steps, out=str(out), ldp=ldp_dir,
                             execute=_execute(planner))
        s = run_plan_eval(cfg, progress=False)
    row = {"task": task, "method": method, "planner": planner, "wm_seed": seed, "budget": budget,
           "episodes": s["episodes"], "success_rate": s["success_rate"],
           "final_latent_distance": s["final_latent_distance"], "time_per_plan_s": s["time_per_plan_s"],
           "env_steps_mean": s.get("env_steps_mean", float("nan")), "anchor": ANCHORS.get(task, ""),
           **stamp(seed, episodes=args.episodes, samples=args.samples, iterations=args.iterations,
                   horizon=5, max_replans=args.max_replans, max_steps=args.max_steps or "task",
                   encoder="efficientnet-lite0 128px")}
    keep_row("planning", key, row)
    return row


def _execute(planner: str) -> int:
    """Model steps run per plan: CEM's default (strict protocol), or the LDP agent's H_a (random copies it)."""
    from agents.ldp import LDPConfig
    from agents.protocols import STRICT

    return LDPConfig().execute if planner == "ldp" else int(STRICT["execute"])


def _budget(planner: str, args: argparse.Namespace) -> str:
    """A short tag of the planner budget, part of each kept row's key."""
    tag = f"e{args.episodes}-r{args.max_replans}" + (f"-t{args.max_steps}" if args.max_steps else "")
    return f"cem-n{args.samples}-i{args.iterations}-{tag}" if planner == "cem" else f"ldp-{tag}"


def _train_ldp(task: str, ckpt: Path, run: Path, args: argparse.Namespace) -> str:
    from agents.ldp import LDPConfig, train_ldp
    from benchmarks.world_model import prepare
    from tcwm_gym.world_model import load_world_model

    out = run / "ldp"
    if not (out / "ldp.pt").exists():
        data, cache = prepare(task, Path("runs/defaults"))
        train_ldp(load_world_model(ckpt, load_encoder=False), data, cache, LDPConfig(steps=args.ldp_steps),
                  out=out, progress=False)
    return str(out)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cem-tasks", nargs="+", default=["wall", "pointmaze"], help="tasks planned with CEM")
    p.add_argument("--ldp-tasks", nargs="*", default=["lift"], help="tasks planned with LDP")
    p.add_argument("--methods", nargs="+", default=METHODS,
                   help="world models compared (random: uniform random actions, same step budget)")
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1], help="world-model seeds")
    p.add_argument("--episodes", type=int, default=10, help="episodes per (task, method, seed)")
    p.add_argument("--samples", type=int, default=100, help="CEM samples (DINO-WM: 300)")
    p.add_argument("--iterations", type=int, default=5, help="CEM iterations (DINO-WM: 10 / 30)")
    p.add_argument("--max-replans", type=int, default=20, help="replanning budget per episode")
    p.add_argument("--max-steps", type=int, default=None, help="env-step limit per episode (default: the task's)")
    p.add_argument("--ldp-steps", type=int, default=2000, help="LDP training steps")
    p.add_argument("--wm-runs", default="runs/bench-wm/runs", help="world-model benchmark runs")
    args = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    for planner, tasks in (("cem", args.cem_tasks), ("ldp", args.ldp_tasks or [])):
        for task in tasks:
            for seed in args.seeds:
                for method in args.methods:
                    row = _plan(task, method, seed, planner, args)
                    logging.info("%s", {k: row[k] for k in ("task", "method", "wm_seed", "success_rate",
                                                            "time_per_plan_s")})
                    write_tables(kept_rows("planning", order=_order))  # current after every run


METHODS = ["tcwm", "dinowm", "random"]
"""Table order of the compared methods."""


def _order(row: dict) -> tuple:
    from tcwm_gym.tasks import TASKS

    return row["budget"], rank(row["task"], list(TASKS)), rank(row["method"], METHODS), row["method"], row["wm_seed"]


NOTES = ("Ours: EfficientNet-Lite0 at 128 px, our own small datasets (see `tcwm info`), cpu-profile models trained "
         "for the same optimiser-step budget by `benchmarks.world_model`, reduced CEM budget on 2 CPU cores, "
         "episode seeds 99 + k. The anchor column quotes published numbers with their (different) setups: "
         "DINOv2 ViT-S at 224 px, thousands of trajectories, GPU-scale CEM; it is not comparable one-to-one.")


def summarise(rows: list[dict]) -> list[dict]:
    """Mean ± std over world-model seeds per (budget, task, method)."""
    return [{"task": task, "method": method, "planner": sel[0]["planner"], "budget": budget, "seeds": len(sel),
             "episodes_per_seed": sel[0]["episodes"], **{c: mean_std(r[c] for r in sel) for c in
                                                         ("success_rate", "time_per_plan_s", "final_latent_distance")},
             "anchor": sel[0]["anchor"]}
            for (budget, task, method), sel in group_rows(rows, "budget", "task", "method").items()]


def write_tables(rows: list[dict]) -> None:
    """Per-run and per-method tables plus a bar chart of success and time per plan."""
    cols = ["task", "method", "planner", "wm_seed", "budget", "episodes", "success_rate", "final_latent_distance",
            "time_per_plan_s", "env_steps_mean", "machine", "load1", "commit", "settings"]
    write_results("planning", rows, "Goal-reaching success (CEM / LDP), TC-WM vs DINO-WM, per run", notes=NOTES,
                  columns=cols)
    write_results("planning_summary", summarise(rows), "Goal-reaching success, mean ± std over world-model seeds",
                  notes=NOTES)
    plot(rows, RESULTS / "planning.png")


def _label(key: tuple, keys: list[tuple]) -> str:
    """``task / planner``, plus the budget's replanning/step limits when the task has several."""
    task, planner, budget = key
    several = sum(k[:2] == (task, planner) for k in keys) > 1
    return f"{task}\n{planner}" + (f"\ne{budget.split('-e', 1)[-1]}" if several else "")


def plot(rows: list[dict], path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    keys = list(dict.fromkeys((r["task"], r["planner"], r["budget"]) for r in rows))  # never mix budgets
    methods = list(dict.fromkeys(r["method"] for r in rows))
    fig = Figure(figsize=(max(6.0, 1.6 * len(keys)), 5.5))
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 1)
    width = 0.8 / max(1, len(methods))
    for j, m in enumerate(methods):
        for i, k in enumerate(keys):
            sel = [r for r in rows if (r["task"], r["planner"], r["budget"]) == k and r["method"] == m]
            if not sel:
                continue
            for ax, col in zip(axes, ("success_rate", "time_per_plan_s")):
                v = np.array([r[col] for r in sel], dtype=float)
                ax.bar(i + j * width, v.mean(), width, yerr=v.std(), color=f"C{j}", capsize=3,
                       label=m if i == 0 else None)
    for ax, title in zip(axes, ("success rate (mean ± std over seeds)", "time per plan [s]")):
        ax.set_xticks([i + 0.4 - width / 2 for i in range(len(keys))], [_label(k, keys) for k in keys], fontsize=8)
        ax.set_title(title)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()
