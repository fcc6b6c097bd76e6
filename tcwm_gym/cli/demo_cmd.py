"""``tcwm demo``: the whole product, small, on the offline default.

collect (Wall, random behaviour) -> embed (EfficientNet-Lite0) -> train (TC-WM, cpu profile)
-> eval (held-out) -> ``gym.make("TCWM-Wall-Goal-v0", checkpoint=...)`` -> CEM-MPC goal
reaching vs random actions -> a result table and plots. Every stage reuses its output when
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
    p.add_argument("--episodes", type=int, default=60, help="episodes collected")
    p.add_argument("--steps", type=int, default=2000, help="optimiser steps of the world model")
    p.add_argument("--plan-episodes", type=int, default=6, help="goal-reaching episodes per agent")
    p.add_argument("--seed", type=int, default=0, help="seed")
    p.set_defaults(func=cmd_demo)


def _random_agent_rate(env, episodes: int, seed: int, max_steps: int) -> float:
    import numpy as np

    rng = np.random.default_rng(seed)
    wins = 0
    for k in range(episodes):
        _, info = env.reset(seed=99 + k)
        ok = info["is_success"]
        for _ in range(max_steps):
            if ok:
                break
            _, _, term, trunc, info = env.step(rng.uniform(-1, 1, env.action_space.shape).astype("float32"))
            ok = info["is_success"]
            if term or trunc:
                break
        wins += int(ok)
    return wins / episodes


def cmd_demo(args: argparse.Namespace) -> int:
    import gymnasium as gym
    import torch
    from rich.console import Console
    from rich.table import Table

    import tcwm_gym  # noqa: F401  (registers the ids)
    from agents.plan_eval import PlanEvalConfig, run_plan_eval
    from tcwm_gym.data.collect import CollectConfig, collect
    from tcwm_gym.data.embed import embed_dataset, embedding_path
    from tcwm_gym.encoders import load_encoder
    from tcwm_gym.evaluation.evaluate import evaluate
    from tcwm_gym.world_model.train import TrainConfig, train

    os.environ.setdefault("MPLBACKEND", "Agg")
    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    console = Console()
    times: dict[str, float] = {}

    t = time.time()
    data = out / "wall.h5"
    if not data.exists():
        console.rule("1/6 collect: Wall, random behaviour policy")
        collect(CollectConfig(task="wall", episodes=args.episodes, max_steps=50, out=str(data), seed=args.seed))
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
        train(TrainConfig(dataset=str(data), out=str(run), seed=args.seed, steps=args.steps,
                          val_every=max(1, min(250, args.steps)), vis_steps=200, threads=1,
                          resume=(run / "train_state.pt").exists()))
    ckpt = run / "best.safetensors"
    times["train"] = time.time() - t

    t = time.time()
    console.rule("4/6 eval: held-out episodes")
    metrics = evaluate(ckpt, data, out_dir=run / "eval", horizons=6)
    times["eval"] = time.time() - t

    t = time.time()
    console.rule("5/6 wrap: gym.make('TCWM-Wall-Goal-v0', checkpoint=...)")
    env = gym.make("TCWM-Wall-Goal-v0", checkpoint=str(ckpt), max_episode_steps=100)
    obs, _ = env.reset(seed=99)
    console.print(f"observation: Dict with {list(obs)}; latent shape {obs['observation'].shape}")
    random_rate = _random_agent_rate(env.unwrapped, args.plan_episodes, args.seed, max_steps=100)
    env.close()

    console.rule("6/6 act: CEM-MPC in the TC-WM latent space vs random actions")
    plan = run_plan_eval(PlanEvalConfig(checkpoint=str(ckpt), episodes=args.plan_episodes, seed=99, max_steps=100,
                                        samples=100, topk=10, iterations=4, max_replans=20,
                                        out=str(out / "plan")))
    times["wrap+act"] = time.time() - t

    s = metrics["summary"]
    table = Table(title="tcwm demo: Wall (held-out episodes / goal-reaching episodes, seed 99)")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    rows = [
        ("latent NMSE, 1-step open loop", f"{s['latent_nmse_h1']:.3f}"),
        ("latent NMSE, last horizon", f"{s['latent_nmse_hK']:.3f}"),
        ("proprio R² from predicted latent, h=1", f"{s['state_r2_proprio_h1']:.3f}"),
        ("probe R² (pooled latent -> proprio)", f"{s['probe_r2'].get('proprio', float('nan')):.3f}"),
        ("effective rank of the latent", f"{s['effective_rank']:.1f}"),
        (f"success rate CEM-MPC ({plan['episodes']} ep.)", f"{plan['success_rate']:.2f}"),
        (f"success rate random actions ({args.plan_episodes} ep.)", f"{random_rate:.2f}"),
        ("time per CEM plan (s)", f"{plan['time_per_plan_s']:.2f}"),
    ] + [(f"time: {k} (s)", f"{v:.0f}") for k, v in times.items()]
    for r in rows:
        table.add_row(*r)
    console.print(table)
    console.print(f"plots: {run / 'eval' / 'rollout_strip.png'}, {run / 'eval' / 'training_curves.png'}, "
                  f"{out / 'plan' / 'episodes.png'}")
    (out / "demo_result.json").write_text(json.dumps(
        {"heldout": s, "cem": {k: v for k, v in plan.items() if k != "config"}, "random_success_rate": random_rate,
         "times_s": times}, indent=2, default=str))
    return 0
