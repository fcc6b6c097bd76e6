"""What one SAC step costs per observation: env step and gradient update, side by side.

Usage::

    python -m benchmarks.sac_step_cost [--tasks cheetah reacher] [--obs latent embedding pixels state]
        [--updates 20] [--rounds 3] [--quiet-wait 180] [--no-write]

A full SAC run per observation takes hours here (``benchmarks.sac_latent``); this benchmark
answers the cheaper question first: what does one step of each observation cost, and so what
would a run at the SAC issue's budget cost on this machine? For every task and observation it
builds the same env and SB3 SAC model ``benchmarks.sac_latent`` trains (MlpPolicy, or
CnnPolicy on 3 stacked 84 × 84 frames for pixels; batch 256, the SB3 defaults), fills the replay
buffer with ``--fill`` real env steps of random actions (timed: the env cost per step, rendering
and the frozen encoder included), then times ``--updates`` gradient steps on that buffer. The
observations' updates are timed in interleaved rounds in one process and each reports its
median round, so load from other processes hits them alike. ``projected_h`` is arithmetic on
the two medians, ``steps × (env + update)``, not a measured run. Writes
``benchmarks/results/sac_step_cost.{csv,md}`` unless ``--no-write``.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from benchmarks.common import QuietGuard, add_quiet_args, stamp, write_results
from benchmarks.sac_latent import DEFAULT_STEPS as BUDGET  # the SAC issue's env steps per run
from benchmarks.sac_latent import OBS, OBS_CONFIG


def build(task: str, obs: str, batch_size: int, fill: int, seed: int, encoder_backend: str) -> tuple[Any, float]:
    """The SAC model of ``benchmarks.sac_latent`` for ``obs`` with a replay buffer of ``fill`` real
    transitions, and the seconds per env step the fill took (random actions, no updates)."""
    from stable_baselines3 import SAC

    from agents.sac import SACConfig, make_env, policy_for

    obs_kw = OBS_CONFIG.get(obs, {"obs": obs})  # latent_task: the latent env emitting z^s
    cfg = SACConfig(task=task, **obs_kw, seed=seed,
                    pixel_size=84, frame_stack=3 if obs == "pixels" else 1, encoder_backend=encoder_backend,
                    max_episode_steps=250)
    env = make_env(cfg)
    env.reset(seed=seed)
    model = SAC(policy_for(cfg.obs), env, buffer_size=fill, learning_starts=fill,
                batch_size=batch_size, seed=seed, verbose=0, device="cpu")
    t0 = time.perf_counter()
    model.learn(total_timesteps=fill)  # learning_starts = fill: collection only, and SB3's logger is set up
    return model, (time.perf_counter() - t0) / fill


def time_updates(models: dict[str, Any], updates: int, rounds: int) -> dict[str, float]:
    """Median seconds per gradient step of each model, timed in interleaved rounds."""
    for model in models.values():
        model.train(gradient_steps=1, batch_size=model.batch_size)  # warm-up: first-call allocations
    per_round = max(1, updates // rounds)
    times: dict[str, list[float]] = {name: [] for name in models}
    for _ in range(rounds):
        for name, model in models.items():
            t0 = time.perf_counter()
            model.train(gradient_steps=per_round, batch_size=model.batch_size)
            times[name].append((time.perf_counter() - t0) / per_round)
    return {name: float(np.median(t)) for name, t in times.items()}


def cost_row(task: str, obs: str, shape: tuple[int, ...], env_s: float, update_s: float) -> dict[str, Any]:
    """One table row: measured ms per env step and per update, the run they project to."""
    steps = BUDGET.get(task)
    row: dict[str, Any] = {"task": task, "obs": obs, "obs_shape": "x".join(map(str, shape)),
                           "env_ms_per_step": 1000 * env_s, "update_ms_per_step": 1000 * update_s,
                           "ms_per_step": 1000 * (env_s + update_s), "budget_steps": steps}
    row["projected_h"] = steps * (env_s + update_s) / 3600 if steps else float("nan")
    return row


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    """Run the benchmark; returns the rows (also written unless ``--no-write``)."""
    import torch

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=["cheetah", "reacher"], help="DMC tasks")
    p.add_argument("--obs", nargs="+", choices=OBS, default=OBS, help="observation kinds")
    p.add_argument("--fill", type=int, default=300, help="random-action env steps timed and put in the buffer")
    p.add_argument("--updates", type=int, default=30, help="timed gradient steps per observation, over all rounds")
    p.add_argument("--rounds", type=int, default=3, help="interleaved timing rounds (the median is reported)")
    p.add_argument("--batch-size", type=int, default=256, help="SAC batch size (benchmarks.sac_latent's)")
    p.add_argument("--encoder-backend", default="onnxruntime", choices=["torch", "onnxruntime"],
                   help="frozen-encoder backend of the latent / embedding observations")
    p.add_argument("--seed", type=int, default=0, help="seed")
    p.add_argument("--no-write", action="store_true", help="print the rows only (smoke runs)")
    add_quiet_args(p)
    args = p.parse_args(argv)
    if min(args.fill, args.updates, args.rounds) < 1:
        p.error("--fill, --updates and --rounds must be >= 1")
    if args.fill < args.batch_size:
        p.error(f"--fill {args.fill} must hold one batch (--batch-size {args.batch_size})")
    torch.set_num_threads(1)  # as every SAC run of benchmarks.sac_latent
    rows = []
    for task in args.tasks:
        with QuietGuard.from_args(args).section(threads=1) as timing:
            built = {obs: build(task, obs, args.batch_size, args.fill, args.seed, args.encoder_backend)
                     for obs in args.obs}
            update_s = time_updates({obs: m for obs, (m, _) in built.items()}, args.updates, args.rounds)
        for obs, (model, env_s) in built.items():
            shape = model.observation_space.shape
            rows.append({**cost_row(task, obs, shape, env_s, update_s[obs]),
                         **stamp(args.seed, fill=args.fill, updates=args.updates, rounds=args.rounds,
                                 batch_size=args.batch_size, encoder_backend=args.encoder_backend,
                                 pixels="CnnPolicy 3x84x84 frames"),
                         **timing})
            model.env.close()
    for r in rows:
        print(f"{r['task']:8s} {r['obs']:12s} env {r['env_ms_per_step']:8.1f} ms  update "
              f"{r['update_ms_per_step']:8.1f} ms  -> {r['projected_h']:.1f} h per run")
    if not args.no_write:
        write_results("sac_step_cost", rows, "SAC cost per step: env step and gradient update per observation",
                      notes="env_ms_per_step: one env step with random actions (simulate, render, encode where "
                            "the observation needs it, buffer insert); update_ms_per_step: one SB3 SAC gradient "
                            "step at the batch size, median of interleaved rounds; projected_h: budget_steps × "
                            "(env + update), arithmetic, not a measured run (evaluations not included).")
    return rows


if __name__ == "__main__":
    main()
