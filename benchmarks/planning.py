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

from benchmarks.common import stamp, write_results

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

    run = Path(args.wm_runs) / task / f"{method}-s{seed}"
    ckpt = run / "best.safetensors"
    if not ckpt.exists():
        raise FileNotFoundError(f"{ckpt} missing: run `python -m benchmarks.world_model --tasks {task} "
                                f"--variants {method} --seeds {seed}` first")
    out = run / f"plan-{planner}-e{args.episodes}-n{args.samples}-i{args.iterations}"
    if (out / "summary.json").exists():
        s = json.loads((out / "summary.json").read_text())
    else:
        ldp_dir = None
        if planner == "ldp":
            ldp_dir = _train_ldp(task, ckpt, run, args)
        cfg = PlanEvalConfig(checkpoint=str(ckpt), planner=planner, episodes=args.episodes, seed=99,
                             samples=args.samples, topk=max(2, args.samples // 10), iterations=args.iterations,
                             max_replans=args.max_replans, out=str(out), ldp=ldp_dir)
        s = run_plan_eval(cfg, progress=False)
    return {"task": task, "method": method, "planner": planner, "wm_seed": seed, "episodes": s["episodes"],
            "success_rate": s["success_rate"], "final_latent_distance": s["final_latent_distance"],
            "time_per_plan_s": s["time_per_plan_s"], "anchor": ANCHORS.get(task, ""),
            **stamp(seed, episodes=args.episodes, samples=args.samples, iterations=args.iterations,
                    horizon=5, max_replans=args.max_replans, encoder="efficientnet-lite0 128px")}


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
    p.add_argument("--methods", nargs="+", default=["tcwm", "dinowm"], help="world models compared")
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1], help="world-model seeds")
    p.add_argument("--episodes", type=int, default=10, help="episodes per (task, method, seed)")
    p.add_argument("--samples", type=int, default=100, help="CEM samples (DINO-WM: 300)")
    p.add_argument("--iterations", type=int, default=5, help="CEM iterations (DINO-WM: 10 / 30)")
    p.add_argument("--max-replans", type=int, default=20, help="replanning budget per episode")
    p.add_argument("--ldp-steps", type=int, default=2000, help="LDP training steps")
    p.add_argument("--wm-runs", default="runs/bench-wm/runs", help="world-model benchmark runs")
    args = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    rows = []
    for planner, tasks in (("cem", args.cem_tasks), ("ldp", args.ldp_tasks or [])):
        for task in tasks:
            for seed in args.seeds:
                for method in args.methods:
                    rows.append(_plan(task, method, seed, planner, args))
                    logging.info("%s", {k: rows[-1][k] for k in ("task", "method", "wm_seed", "success_rate",
                                                                 "time_per_plan_s")})
    write_results("planning", rows, "Goal-reaching success (CEM / LDP), TC-WM vs DINO-WM",
                  notes="Ours: EfficientNet-Lite0 at 128 px, our own small datasets (see `tcwm info`), cpu-profile "
                        "models trained for the same step budget, reduced CEM budget on 2 CPU cores. The anchor "
                        "column quotes published numbers with their (different) setups; it is not comparable "
                        "one-to-one.")


if __name__ == "__main__":
    main()
