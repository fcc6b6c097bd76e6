"""The goal-reaching evaluation protocol behind ``tcwm plan`` (DINO-WM style).

For each episode ``k``: reset the task with seed ``seed + k``, take a goal from the task's
goal sampler (the protocol of DESIGN §5: Maze free cells, Wall the opposite room, Push-T a
state 25 steps along a scripted push, DMC a reached pose, robosuite a successful state),
then plan in latent space and execute closed loop until the simulator's own success test
passes, the episode's step limit is hit, or the replanning budget is spent.

Writes ``episodes.csv`` (one row per episode), ``summary.json`` (success rate, mean final
latent distance, time per plan) and ``episodes.png`` (start, a few executed frames and the
goal of the first episodes) to the output folder.
"""

from __future__ import annotations

import csv
import json
import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from tqdm.auto import tqdm
from tcwm_gym.atomic import atomic_path, write_text_atomic

__all__ = ["PlanEvalConfig", "run_plan_eval"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PlanEvalConfig:
    """Options of ``tcwm plan``."""

    checkpoint: str
    """World-model checkpoint (.safetensors)."""
    planner: Literal["cem", "ldp", "random"] = "cem"
    """Planner: CEM-MPC, latent diffusion planning, or uniform random actions (baseline)."""
    episodes: int = 50
    """Evaluation episodes."""
    seed: int = 99
    """Seed of episode k is seed + k (start state and goal)."""
    max_steps: int | None = None
    """Env-step limit per episode (default: the task's episode length)."""
    ldp: str | None = None
    """Folder of a trained LDP planner (`--planner ldp`)."""
    horizon: int = 5
    """CEM planning horizon (model steps)."""
    samples: int = 300
    """CEM samples per iteration."""
    topk: int = 30
    """CEM elites."""
    iterations: int = 10
    """CEM iterations per plan (DINO-WM: 10 Maze/Wall, 30 Push-T)."""
    execute: int = 5
    """Model steps executed before replanning."""
    alpha_proprio: float = 0.0
    """Weight of the proprio term of the CEM cost (DINO-WM: 0 Maze, 1 Push-T/Wall)."""
    max_replans: int = 50
    """Replanning budget per episode."""
    plan_history: bool = False
    """CEM: plan from the last num_hist observed frames and actions (slower) instead of the current frame only."""
    out: str | None = None
    """Output folder (default: <checkpoint dir>/plan-<planner>)."""
    strip_episodes: int = 3
    """Episodes drawn in episodes.png."""
    threads: int = 1
    """torch CPU threads."""


def _make_agent(cfg: PlanEvalConfig, wm: Any, env: Any) -> Any:
    if cfg.planner == "random":
        from agents.common import RandomAgent

        return RandomAgent(env.action_space, wm.frameskip, execute=cfg.execute, seed=cfg.seed)
    if cfg.planner == "cem":
        from agents.cem import CEMAgent, CEMConfig

        return CEMAgent(wm, CEMConfig(horizon=cfg.horizon, samples=cfg.samples, topk=cfg.topk,
                                      iterations=cfg.iterations, execute=cfg.execute,
                                      alpha_proprio=cfg.alpha_proprio, max_replans=cfg.max_replans,
                                      seed=cfg.seed), rollout=env.imagine)
    from agents.ldp import LDPAgent

    if not cfg.ldp:
        raise ValueError("--planner ldp needs --ldp DIR (train one with `tcwm train-ldp`)")
    return LDPAgent.load(cfg.ldp, wm)


def _episode(env: Any, agent: Any, cfg: PlanEvalConfig, seed: int, keep_frames: bool) -> dict[str, Any]:
    obs, info = env.reset(seed=seed)
    if hasattr(agent, "reset"):
        agent.reset(seed=seed)
    frames = [env.task.render()] if keep_frames else []
    goal_frame = env.goal_frame if keep_frames else None
    steps, plans, success = 0, 0, bool(info["is_success"])
    t_plan = 0.0
    done = success
    while not done:
        if plans >= cfg.max_replans:
            break
        t0 = time.perf_counter()
        if cfg.plan_history and cfg.planner == "cem":
            z_hist, a_hist = env.history()
            actions = agent.env_actions(z_hist[0], env.goal_latent(), a_hist=None if a_hist is None else a_hist[0])
        else:
            actions = agent.env_actions(env.current_latent(), env.goal_latent())
        t_plan += time.perf_counter() - t0
        plans += 1
        for a in actions:
            obs, _, term, trunc, info = env.step(a)
            steps += 1
            if info["is_success"]:
                success = True
            if success or term or trunc:
                done = True
                break
        if keep_frames:
            frames.append(env.task.render())
    return {"seed": seed, "success": bool(success), "env_steps": steps, "plans": plans,
            "final_latent_distance": float(info["latent_distance"]),
            "time_per_plan_s": t_plan / max(1, plans), "frames": frames, "goal_frame": goal_frame}


def run_plan_eval(cfg: PlanEvalConfig, progress: bool = True) -> dict[str, Any]:
    """Run the protocol; returns the summary (also written to ``summary.json``)."""
    import torch

    from tcwm_gym.envs.planning_env import TCWMPlanningEnv
    from tcwm_gym.world_model import load_world_model

    torch.set_num_threads(cfg.threads)
    wm = load_world_model(cfg.checkpoint)
    out = Path(cfg.out or Path(cfg.checkpoint).parent / f"plan-{cfg.planner}")
    out.mkdir(parents=True, exist_ok=True)
    env = TCWMPlanningEnv(wm.task, wm, max_episode_steps=cfg.max_steps)
    agent = _make_agent(cfg, wm, env)
    rows, strips = [], []
    for k in tqdm(range(cfg.episodes), desc=f"plan {cfg.planner} {wm.task}", disable=not progress):
        ep = _episode(env, agent, cfg, cfg.seed + k, keep_frames=k < cfg.strip_episodes)
        if k < cfg.strip_episodes:
            strips.append(ep)
        rows.append({key: v for key, v in ep.items() if key not in ("frames", "goal_frame")})
    env.close()
    succ = np.array([r["success"] for r in rows], dtype=float)
    summary = {"task": wm.task, "method": wm.method, "planner": cfg.planner, "episodes": len(rows),
               "success_rate": float(succ.mean()), "final_latent_distance": float(np.mean([r["final_latent_distance"] for r in rows])),
               "time_per_plan_s": float(np.mean([r["time_per_plan_s"] for r in rows])),
               "env_steps_mean": float(np.mean([r["env_steps"] for r in rows])), "config": asdict(cfg)}
    with atomic_path(out / "episodes.csv") as tmp, tmp.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2))
    _strip_figure(strips, out / "episodes.png")
    summary["out"] = str(out)
    return summary


def _strip_figure(episodes: list[dict[str, Any]], path: Path, cols: int = 6) -> None:
    """Start frame, evenly spaced executed frames, and the goal, one row per episode."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not episodes:
        return
    rows = []
    for ep in episodes:
        frames = ep["frames"]
        idx = np.linspace(0, len(frames) - 1, num=min(cols, len(frames))).round().astype(int)
        rows.append([frames[i] for i in idx] + ([ep["goal_frame"]] if ep["goal_frame"] is not None else []))
    width = max(len(p) for p in rows)  # short episodes need fewer columns
    fig = Figure(figsize=(1.6 * width, 1.7 * len(episodes)))
    FigureCanvasAgg(fig)
    for r, (ep, panels) in enumerate(zip(episodes, rows)):
        for c, img in enumerate(panels):
            ax = fig.add_subplot(len(episodes), width, r * width + c + 1)
            ax.imshow(img)
            ax.set_xticks([])
            ax.set_yticks([])
            if c == len(panels) - 1 and ep["goal_frame"] is not None:
                ax.set_title("goal", fontsize=8)
        fig.axes[-len(panels)].set_title(f"seed {ep['seed']}: {'success' if ep['success'] else 'fail'}", fontsize=8)
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=90)
