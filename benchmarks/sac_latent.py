"""SAC on TC-WM latents vs raw frozen embeddings vs pixels (CnnPolicy) vs true state.

Usage::

    python -m benchmarks.sac_latent [--tasks reacher cheetah] [--seeds 0 1] [--steps 5000]

Every row is one SAC run with the same simulator, reward, number of environment steps,
seed and SAC hyper-parameters; only the observation differs. Finished runs are reused when
re-run. Outputs ``benchmarks/results/sac_latent.{csv,md}`` (final deterministic return per
run), ``sac_latent_summary.{csv,md}`` (mean ± std over seeds) and ``sac_latent.png``
(learning curves).
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

import numpy as np

from benchmarks.common import RESULTS, group_rows, keep_row, kept_row, kept_rows, mean_std, stamp, write_results

OBS = ["latent", "embedding", "pixels", "state"]


def run_one(task: str, obs: str, seed: int, args: argparse.Namespace) -> dict:
    from agents.sac import SACConfig, train_sac

    key = f"{task}-{obs}-s{seed}-{args.steps}steps"
    if (row := kept_row("sac_latent", key)) is not None:
        return row
    out = Path(args.work_dir) / task / f"{obs}-s{seed}"
    done = out / "bench.json"
    if done.exists():
        row = json.loads(done.read_text())
        if row.get("env_steps") == args.steps:  # a finished run whose kept row was removed; other budgets rerun
            keep_row("sac_latent", key, row)
            return row
    cfg = SACConfig(task=task, obs=obs, total_steps=args.steps, learning_starts=min(1000, args.steps // 5),
                    eval_every=max(1, args.steps // 4), eval_episodes=args.eval_episodes, seed=seed, out=str(out),
                    progress=False, max_episode_steps=args.episode_steps, buffer_size=args.steps)
    t0 = time.time()
    res = train_sac(cfg)
    row = {"task": task, "obs": obs, "seed": seed, "env_steps": args.steps, "final_return": res["final_return"],
           "curve": json.dumps(res["curve"]), "wall_s": time.time() - t0,
           **stamp(seed, env_steps=args.steps, episode_steps=args.episode_steps, eval_episodes=args.eval_episodes,
                   sac="sb3-defaults batch256 lr3e-4")}
    done.write_text(json.dumps(row))
    keep_row("sac_latent", key, row)
    return row


def _order(row: dict) -> tuple:
    return (row["task"] != "reacher", row["task"], row["env_steps"], row["seed"], OBS.index(row["obs"]))


def plot(rows: list[dict], path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    panels = list(dict.fromkeys((r["task"], r["env_steps"]) for r in rows))
    fig = Figure(figsize=(5 * len(panels), 3.5))
    FigureCanvasAgg(fig)
    for i, (task, steps_total) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), i + 1)
        for j, obs in enumerate(OBS):
            curves = [json.loads(r["curve"]) for r in rows
                      if (r["task"], r["env_steps"], r["obs"]) == (task, steps_total, obs)]
            if not curves:
                continue
            n = min(len(c) for c in curves)
            steps = [c["step"] for c in curves[0][:n]]
            vals = np.array([[c["return_mean"] for c in cur][:n] for cur in curves])
            ax.plot(steps, vals.mean(0), label=obs, color=f"C{j}")
            ax.fill_between(steps, vals.mean(0) - vals.std(0), vals.mean(0) + vals.std(0), color=f"C{j}", alpha=0.2)
        ax.set_title(f"{task}: SAC eval return ({len(curves)} seeds)", fontsize=10)
        ax.set_xlabel("env steps")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=["reacher", "cheetah"], help="DMC tasks")
    p.add_argument("--obs", nargs="+", default=OBS, help="observation kinds")
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1], help="seeds")
    p.add_argument("--steps", type=int, default=5000, help="environment steps per run (equal for all)")
    p.add_argument("--episode-steps", type=int, default=250, help="episode length (task steps, action repeat 2)")
    p.add_argument("--eval-episodes", type=int, default=3, help="episodes per evaluation")
    p.add_argument("--work-dir", default="runs/bench-sac", help="run folders (not committed)")
    args = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    for task in args.tasks:
        for seed in args.seeds:
            for obs in args.obs:
                row = run_one(task, obs, seed, args)
                logging.info("%s %s seed %d: final return %.1f", task, obs, seed, row["final_return"])
                _write(kept_rows("sac_latent", order=_order))  # every kept row, current after each run


def _write(rows: list[dict]) -> None:
    cols = ["task", "obs", "seed", "env_steps", "final_return", "wall_s", "machine", "load1", "commit", "settings"]
    write_results("sac_latent", rows, "SAC: latent vs embedding vs pixels vs state (equal env steps)",
                  notes="Rows with the same task and env_steps share simulator, reward, episode length (settings), "
                        "SAC hyper-parameters and seeds; only the observation differs. Env steps are agent steps "
                        "(action repeat 2). final_return: deterministic policy on a separate eval env.", columns=cols)
    summ = []
    for (task, steps, obs), sel in group_rows(rows, "task", "env_steps", "obs").items():
        # Area under the learning curve: less noisy than the last evaluation alone.
        auc = [np.mean([c["return_mean"] for c in json.loads(r["curve"])]) for r in sel]
        summ.append({"task": task, "env_steps": steps, "obs": obs, "seeds": len(sel),
                     "return": mean_std((r["final_return"] for r in sel), digits=1),
                     "curve_mean_return": mean_std(auc, digits=1),
                     "wall_s_mean": float(np.mean([r["wall_s"] for r in sel]))})
    write_results("sac_latent_summary", summ, "SAC final return, mean ± std over seeds",
                  notes="return: the last evaluation; curve_mean_return: the mean over all evaluations of the run "
                        "(area under the learning curve), then mean ± std over seeds.")
    plot(rows, RESULTS / "sac_latent.png")

if __name__ == "__main__":
    main()
