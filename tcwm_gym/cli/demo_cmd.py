"""``tcwm demo``: the whole product, small, on the offline default.

collect (Wall, random behaviour) -> embed (EfficientNet-Lite0) -> train (TC-WM, cpu profile)
-> eval (held-out) -> ``gym.make("TCWM-Wall-Goal-v0", checkpoint=...)`` -> CEM-MPC goal
reaching in the other room (the strict protocol) vs random actions -> a result table and plots. Every stage reuses its output when
re-run, so an interrupted demo resumes.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``tcwm demo`` to the parser."""
    p = sub.add_parser("demo", help="run collect -> embed -> train -> eval -> wrap -> act, small")
    p.add_argument("--out", default="demo_run", help="folder for every artefact")
    p.add_argument("--episodes", type=int, default=160, help="Wall episodes collected (100 steps each)")
    p.add_argument("--steps", type=int, default=1500, help="optimiser steps of the world model")
    p.add_argument("--vis-steps", type=int, default=800, help="steps of the visualisation-only pixel decoder")
    p.add_argument("--plan-episodes", type=int, default=10, help="goal-reaching episodes per agent")
    p.add_argument("--plan-steps", type=int, default=200, help="env-step budget of one goal-reaching episode")
    p.add_argument("--horizon", type=int, default=10, help="CEM planning horizon in model steps (5 env steps each)")
    p.add_argument("--seed", type=int, default=0, help="seed of data, split and training")
    p.set_defaults(func=cmd_demo)


def cmd_demo(args: argparse.Namespace) -> int:
    import gymnasium as gym
    import torch
    from rich.console import Console
    from rich.table import Table

    import tcwm_gym  # noqa: F401  (registers the ids)
    from agents.plan_eval import PlanEvalConfig, run_plan_eval
    from tcwm_gym.data.collect import CollectConfig, collect
    from tcwm_gym.data.embed import embed_dataset, embedding_path
    from tcwm_gym.defaults import RECIPES
    from tcwm_gym.encoders import load_encoder
    from tcwm_gym.provenance import load_average, provenance
    from tcwm_gym.evaluation.evaluate import evaluate
    from tcwm_gym.world_model.train import TrainConfig, train

    os.environ.setdefault("MPLBACKEND", "Agg")
    torch.set_num_threads(1)
    load_start = load_average()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    console = Console()
    times: dict[str, float] = {}

    t = time.time()
    data = out / "wall.h5"
    if not data.exists():
        console.rule("1/6 collect: Wall, random behaviour policy")
        collect(CollectConfig(task="wall", episodes=args.episodes, max_steps=100, out=str(data), seed=args.seed))
    times["collect"] = time.time() - t

    t = time.time()
    enc = load_encoder("efficientnet-lite0")
    if not embedding_path(data, enc.info.name).exists():
        console.rule("2/6 embed: frozen EfficientNet-Lite0 (ImageNet weights), 4x4x320 tokens")
        embed_dataset(data, enc)
    times["embed"] = time.time() - t

    t = time.time()
    run = out / "run"
    if not (run / "best.safetensors").exists():
        console.rule("3/6 train: TC-WM, cpu profile")
        train(TrainConfig(dataset=str(data), out=str(run), seed=args.seed, steps=args.steps, lr=RECIPES["wall"].lr,
                          val_every=max(1, min(250, args.steps)), vis_steps=args.vis_steps, threads=1,
                          resume=(run / "train_state.pt").exists()))
    ckpt = run / "best.safetensors"
    times["train"] = time.time() - t

    t = time.time()
    console.rule("4/6 eval: held-out episodes")
    metrics = evaluate(ckpt, data, out_dir=run / "eval", horizons=6)
    times["eval"] = time.time() - t

    t = time.time()
    console.rule("5/6 wrap: gym.make('TCWM-Wall-Goal-v0', checkpoint=...)")
    env = gym.make("TCWM-Wall-Goal-v0", checkpoint=str(ckpt), max_episode_steps=args.plan_steps)
    obs, _ = env.reset(seed=99)
    console.print(f"observation: Dict with {list(obs)}; latent shape {obs['observation'].shape}")
    env.close()
    times["wrap"] = time.time() - t

    t = time.time()
    console.rule("6/6 act: CEM-MPC in the TC-WM latent vs random actions, strict protocol (goal in the other room)")
    common = dict(checkpoint=str(ckpt), protocol="strict", episodes=args.plan_episodes, seed=99,
                  max_steps=args.plan_steps)
    plan = run_plan_eval(PlanEvalConfig(**common, planner="cem", horizon=args.horizon, samples=100, topk=10,
                                        iterations=5, out=str(out / "plan")))
    rand = run_plan_eval(PlanEvalConfig(**common, planner="random", out=str(out / "plan-random")))
    times["act"] = time.time() - t

    s = metrics["summary"]
    table = Table(title="tcwm demo: Wall (held-out episodes; goal-reaching episodes seed 99+, goal in the other room)")
    table.add_column("quantity")
    table.add_column("value", justify="right")

    def rate(r: dict) -> str:
        lo, hi = r["success_ci95"]
        return f"{r['successes']}/{r['episodes']} = {r['success_rate']:.2f} [{lo:.2f}, {hi:.2f}]"

    rows = [
        ("latent NMSE, 1-step open loop", f"{s['latent_nmse_h1']:.3f}"),
        ("latent NMSE, 5 steps open loop", f"{s['latent_nmse_h5']:.3f}"),
        ("proprio R² from predicted latent, h=1 / h=5",
         f"{s['state_r2_proprio_h1']:.3f} / {s['state_r2_proprio_h5']:.3f}"),
        ("z^s dims selected (of d_z)", f"{len(metrics['task_dims'])} / {metrics['latent_dim']}"),
        ("effective rank of the latent", f"{s['effective_rank']:.1f}"),
        (f"success CEM-MPC, horizon {args.horizon} (95% Wilson)", rate(plan)),
        ("success random actions (95% Wilson)", rate(rand)),
        ("time per CEM plan (s)", f"{plan['time_per_plan_s']:.2f}"),
    ] + [(f"time: {k} (s)", f"{v:.0f}") for k, v in times.items()] + [("time: total (s)", f"{sum(times.values()):.0f}")]
    for r in rows:
        table.add_row(*r)
    console.print(table)
    console.print(f"plots: {run / 'eval' / 'rollout_strip.png'}, {run / 'eval' / 'training_curves.png'}, "
                  f"{out / 'plan' / 'episodes.png'}")
    (out / "demo_result.json").write_text(json.dumps(
        {"heldout": s, "task_dims": metrics["task_dims"], "provenance": provenance(load1_start=load_start),
         "settings": {k: v for k, v in vars(args).items() if k != "func"},
         "cem": {k: v for k, v in plan.items() if k != "config"},
         "random": {k: v for k, v in rand.items() if k != "config"}, "times_s": times}, indent=2, default=str))
    return 0
