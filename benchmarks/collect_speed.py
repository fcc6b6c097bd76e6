"""Collection speed: frames/s per task (step + render) and encoder images/s, 1 vs 2 threads.

Usage::

    python -m benchmarks.collect_speed [--tasks wall cheetah ...] [--backends torch onnxruntime] [--steps 100]
        [--image-size 128] [--quiet-wait 180]

Writes ``benchmarks/results/collect_speed.{csv,md}``. Each measurement runs in its own
process with a fixed thread count, so one measurement never disturbs another, after the
quiet-machine guard (``benchmarks.quiet``) has waited for other load to settle.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

from benchmarks.common import QuietGuard, add_quiet_args, stamp, write_results


def _sim_speed(task_name: str, steps: int, image_size: int, seed: int) -> dict:
    import numpy as np

    from tcwm_gym.tasks import make_task

    task = make_task(task_name, image_size=image_size)
    task.reset(seed=seed)
    task.render()  # first render builds GL contexts; not part of the steady state
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    for _ in range(steps):
        task.step(rng.uniform(-1, 1, task.spec.action_dim))
        task.render()
    dt = time.perf_counter() - t0
    task.close()
    return {"ms_per_frame": 1000 * dt / steps, "per_s": steps / dt}


def _encoder_speed(name: str, image_size: int, batch: int, reps: int, backend: str = "torch") -> dict:
    import numpy as np

    from tcwm_gym.encoders import load_encoder

    enc = load_encoder(name, input_size=image_size, backend=backend)
    frames = np.random.default_rng(0).integers(0, 256, (batch, image_size, image_size, 3), dtype=np.uint8)
    enc.encode(frames)  # warm-up
    t0 = time.perf_counter()
    for _ in range(reps):
        enc.encode(frames)
    dt = time.perf_counter() - t0
    return {"ms_per_frame": 1000 * dt / (reps * batch), "per_s": reps * batch / dt,
            "tokens": f"{enc.info.num_tokens}x{enc.info.dim}"}


def _child(kind: str, name: str, threads: int, args: argparse.Namespace, backend: str = "torch") -> dict:
    """Run one measurement in a fresh process pinned to ``threads`` threads."""
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), MKL_NUM_THREADS=str(threads), MUJOCO_GL="egl")
    code = (
        "import json, torch, sys; torch.set_num_threads(%d); "
        "from benchmarks.collect_speed import _sim_speed, _encoder_speed; "
        "print(json.dumps(%s))"
    ) % (
        threads,
        f"_sim_speed({name!r}, {args.steps}, {args.image_size}, {args.seed})" if kind == "sim"
        else f"_encoder_speed({name!r}, {args.image_size}, {args.batch}, {args.reps}, {backend!r})",
    )
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    if out.returncode != 0:
        return {"error": out.stderr.strip().splitlines()[-1] if out.stderr.strip() else "failed"}
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    from tcwm_gym.tasks import task_names

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=task_names(), help="tasks to time")
    p.add_argument("--encoders", nargs="+", default=["efficientnet-lite0", "random"], help="encoders to time")
    p.add_argument("--backends", nargs="+", default=["torch", "onnxruntime"], choices=["torch", "onnxruntime"],
                   help="encoder backends to time (every encoder on each)")
    p.add_argument("--steps", type=int, default=100, help="steps per task measurement")
    p.add_argument("--image-size", type=int, default=128, help="frame size in pixels")
    p.add_argument("--batch", type=int, default=64, help="encoder batch size")
    p.add_argument("--reps", type=int, default=5, help="encoder batches timed")
    p.add_argument("--seed", type=int, default=0, help="seed")
    add_quiet_args(p)
    args = p.parse_args()
    guard = QuietGuard.from_args(args)
    rows = []
    for task in args.tasks:
        for threads in (1, 2):
            with guard.section(threads) as timing:
                r = _child("sim", task, threads, args)
            rows.append({"kind": "task step+render", "name": task, "threads": threads, **r,
                         **stamp(args.seed, steps=args.steps, image_size=args.image_size), **timing})
            print(rows[-1], flush=True)
    for enc in args.encoders:
        for backend in args.backends:
            for threads in (1, 2):
                with guard.section(threads) as timing:
                    r = _child("enc", enc, threads, args, backend)
                rows.append({"kind": "encoder", "name": enc, "backend": backend, "threads": threads, **r,
                             **stamp(args.seed, batch=args.batch, reps=args.reps, image_size=args.image_size),
                             **timing})
                print(rows[-1], flush=True)
    cols = ["kind", "name", "backend", "threads", "ms_per_frame", "per_s", "tokens", "error", "loaded", "load1", "load1_end",
            "quiet_wait_s", "machine", "seed", "commit", "settings"]
    write_results("collect_speed", rows, "Collection speed (frames/s per task, encoder images/s)",
                  notes="Steady state after one warm-up render/batch; each row measured in its own process.",
                  columns=cols)


if __name__ == "__main__":
    main()
