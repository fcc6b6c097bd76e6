"""Overhead of the latent observation: ms per env step, TCWM env vs the raw rendering env.

Usage::

    python -m benchmarks.wrapper_overhead [--tasks wall reacher] [--num-envs 1 8] [--steps 200]
        [--backends torch onnxruntime] [--rounds 5] [--quiet-wait 180] [--no-write]

For each task and number of sub-envs it times ``step`` of (a) the plain ``TCWMTask-*`` env
(simulate + render) and (b) the same env behind the TC-WM latent wrapper (simulate + render +
frozen encoder + projection; one batched encoder call for all sub-envs), once per encoder
backend, side by side in one row. The variants are timed in interleaved rounds in the same
process (raw, torch, onnxruntime, raw, ...) and each reports its median round, so that load
from other processes hits all of them alike and the ratios stay meaningful on a shared machine;
before each timing the quiet-machine guard (``benchmarks.quiet``) waits for other load to settle.
Writes ``benchmarks/results/wrapper_overhead.{csv,md}`` unless ``--no-write``.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from benchmarks.common import QuietGuard, add_quiet_args, stamp, write_results

BACKEND_COLUMNS = {"torch": "torch", "onnxruntime": "ort"}
"""Encoder backend -> the short name its columns use."""


def _actions(venv: Any, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(-1, 1, (venv.num_envs,) + venv.single_action_space.shape).astype(np.float32)


def _time_round(venv: Any, steps: int, rng: np.random.Generator) -> float:
    """Mean ms per vector step over ``steps`` steps (autoreset keeps episodes going)."""
    t0 = time.perf_counter()
    for _ in range(steps):
        venv.step(_actions(venv, rng))
    return 1000 * (time.perf_counter() - t0) / steps


def time_variants(variants: dict[str, Any], steps: int, rounds: int, seed: int) -> dict[str, float]:
    """Median ms per vector step of each vector env, timed in interleaved rounds.

    Args:
        variants: name -> vector env (already built).
        steps: timed steps in all, split evenly over the rounds.
        rounds: number of interleaved rounds.
        seed: seed of the resets and of the random actions.
    """
    rngs = {}
    for name, venv in variants.items():
        venv.reset(seed=seed)
        rngs[name] = np.random.default_rng(seed)
        venv.step(_actions(venv, rngs[name]))  # warm-up: first-call allocations, lazy graph setup
    per_round = max(1, steps // rounds)
    times: dict[str, list[float]] = {name: [] for name in variants}
    for _ in range(rounds):
        for name, venv in variants.items():
            times[name].append(_time_round(venv, per_round, rngs[name]))
    return {name: float(np.median(t)) for name, t in times.items()}


class EncoderOnly:
    """The frozen encoder alone on a fixed batch of real frames, timed like a vector env.

    Its ``step`` is one batched ``encode`` call on ``num_envs`` frames: the part of a latent
    step no wrapper code can remove, so ``raw + encoder`` is the floor of the latent env's time.
    """

    def __init__(self, encoder: Any, frames: np.ndarray, action_space: Any) -> None:
        self.encoder, self.frames = encoder, np.ascontiguousarray(frames)
        self.num_envs, self.single_action_space = len(frames), action_space

    def reset(self, seed: int | None = None) -> None:
        return None

    def step(self, actions: np.ndarray) -> None:
        self.encoder.encode(self.frames)

    def close(self) -> None:
        return None


def overhead_row(task: str, num_envs: int, ms: dict[str, float], backends: list[str]) -> dict[str, Any]:
    """One table row: raw ms, then per backend its ms, ratio to raw and overhead per env step.

    Where ``ms`` also has ``"<backend>:encoder"`` (one batched encode of ``num_envs`` frames), the
    row gives the encoder's ms per image and the floor ratio ``(raw + encoder) / raw``.
    """
    row: dict[str, Any] = {"task": task, "num_envs": num_envs, "raw_ms_per_step": ms["raw"]}
    for backend in backends:
        short = BACKEND_COLUMNS[backend]
        row[f"{short}_ms_per_step"] = ms[backend]
    for backend in backends:
        short = BACKEND_COLUMNS[backend]
        row[f"{short}_ratio"] = ms[backend] / ms["raw"]
        row[f"{short}_overhead_ms_per_env_step"] = (ms[backend] - ms["raw"]) / num_envs
        if (enc := ms.get(f"{backend}:encoder")) is not None:
            row[f"{short}_encoder_ms_per_img"] = enc / num_envs
            row[f"{short}_floor_ratio"] = (ms["raw"] + enc) / ms["raw"]
    return row


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    """Run the benchmark; returns the rows (also written unless ``--no-write``)."""
    import gymnasium as gym
    import torch

    import tcwm_gym  # noqa: F401
    from tcwm_gym.envs.factory import make_latent_vec_env
    from tcwm_gym.envs.model_source import default_checkpoint
    from tcwm_gym.envs.registration import task_id

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=["wall", "reacher"], help="tasks (need a shipped checkpoint)")
    p.add_argument("--num-envs", nargs="+", type=int, default=[1, 8], help="sub-env counts")
    p.add_argument("--steps", type=int, default=200, help="timed vector steps per variant, over all rounds")
    p.add_argument("--rounds", type=int, default=5, help="interleaved timing rounds (the median is reported)")
    p.add_argument("--backends", nargs="+", choices=list(BACKEND_COLUMNS), default=list(BACKEND_COLUMNS),
                   help="encoder backends of the latent env")
    p.add_argument("--threads", type=int, default=1, help="torch / onnxruntime threads in the main process")
    p.add_argument("--seed", type=int, default=0, help="seed")
    p.add_argument("--no-write", action="store_true", help="print the rows only (smoke runs)")
    add_quiet_args(p)
    args = p.parse_args(argv)
    guard = QuietGuard.from_args(args)
    torch.set_num_threads(args.threads)  # the onnxruntime session takes the same count
    rows = []
    for task in args.tasks:
        ckpt = default_checkpoint(task)
        for n in args.num_envs:
            variants = {"raw": gym.make_vec(task_id(task), num_envs=n, vectorization_mode="sync")}
            for backend in args.backends:
                variants[backend] = make_latent_vec_env(task, n, checkpoint=ckpt, vectorization_mode="sync",
                                                        encoder_backend=backend)
            frames = variants["raw"].reset(seed=args.seed)[0]["pixels"]  # real frames of this task
            for backend in args.backends:
                variants[f"{backend}:encoder"] = EncoderOnly(variants[backend].wm.encoder, frames,
                                                             variants["raw"].single_action_space)
            with guard.section(args.threads) as timing:
                ms = time_variants(variants, args.steps, args.rounds, args.seed)
            for venv in variants.values():
                venv.close()
            rows.append({**overhead_row(task, n, ms, args.backends),
                         **stamp(args.seed, steps=args.steps, rounds=args.rounds, threads=args.threads,
                                 vectorization="sync", checkpoint=ckpt.name), **timing})
            print(rows[-1], flush=True)
    if not args.no_write:
        write_results("wrapper_overhead", rows, "Latent-wrapper overhead (ms per vector step), both encoder backends",
                      notes="raw = TCWMTask-* (simulate + render); torch / ort = the same behind "
                            "TCWMVectorObservationWrapper (+ frozen EfficientNet-Lite0 + projection, one batched "
                            "call) with the torch or the onnxruntime encoder backend; medians of interleaved rounds. "
                            "*_encoder_ms_per_img: the encoder alone, one batched call on num_envs real frames of "
                            "the task, timed in the same rounds; *_floor_ratio = (raw + encoder) / raw, the "
                            "ratio no wrapper code can go below with that encoder.")
    return rows


if __name__ == "__main__":
    main()
