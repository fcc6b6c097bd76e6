"""Overhead of the latent observation: ms per env step, TCWM env vs the raw rendering env.

Usage::

    python -m benchmarks.wrapper_overhead [--tasks wall reacher] [--steps 200] [--num-envs 1 4]

For each task and number of sub-envs it times ``step`` of (a) the plain ``TCWMTask-*`` env
(simulate + render) and (b) the same env behind the TC-WM latent wrapper (simulate + render +
frozen encoder + projection; one batched encoder call for all sub-envs), in the same process,
one after the other. Writes ``benchmarks/results/wrapper_overhead.{csv,md}``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from benchmarks.common import stamp, write_results


def _time_vec(venv, steps: int, seed: int) -> float:
    venv.reset(seed=seed)
    rng = np.random.default_rng(seed)
    n = venv.num_envs
    venv.step(rng.uniform(-1, 1, (n,) + venv.single_action_space.shape).astype(np.float32))  # warm-up
    t0 = time.perf_counter()
    for _ in range(steps):
        venv.step(rng.uniform(-1, 1, (n,) + venv.single_action_space.shape).astype(np.float32))
    return 1000 * (time.perf_counter() - t0) / steps


def main() -> None:
    import gymnasium as gym
    import torch

    import tcwm_gym  # noqa: F401
    from tcwm_gym.envs.factory import make_latent_vec_env, default_checkpoint
    from tcwm_gym.envs.registration import task_id

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=["wall", "reacher"], help="tasks (need a shipped checkpoint)")
    p.add_argument("--num-envs", nargs="+", type=int, default=[1, 4], help="sub-env counts")
    p.add_argument("--steps", type=int, default=200, help="timed vector steps")
    p.add_argument("--threads", type=int, default=1, help="torch threads in the main process")
    p.add_argument("--seed", type=int, default=0, help="seed")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    rows = []
    for task in args.tasks:
        ckpt = default_checkpoint(task)
        for n in args.num_envs:
            raw = gym.make_vec(task_id(task), num_envs=n, vectorization_mode="sync")
            ms_raw = _time_vec(raw, args.steps, args.seed)
            raw.close()
            lat = make_latent_vec_env(task, n, checkpoint=ckpt, vectorization_mode="sync")
            ms_lat = _time_vec(lat, args.steps, args.seed)
            lat.close()
            rows.append({"task": task, "num_envs": n, "raw_ms_per_step": ms_raw, "tcwm_ms_per_step": ms_lat,
                         "overhead_ms_per_env_step": (ms_lat - ms_raw) / n, "ratio": ms_lat / ms_raw,
                         **stamp(args.seed, steps=args.steps, threads=args.threads, vectorization="sync",
                                 checkpoint=ckpt.name)})
            print(rows[-1], flush=True)
    write_results("wrapper_overhead", rows, "Latent-wrapper overhead (ms per vector step)",
                  notes="raw = TCWMTask-* (simulate + render); tcwm = the same behind TCWMVectorObservationWrapper "
                        "(+ frozen EfficientNet-Lite0 + projection, one batched call).")


if __name__ == "__main__":
    main()
