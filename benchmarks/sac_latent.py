"""SAC on TC-WM latents (pooled and task part) vs raw frozen embeddings vs pixels (CnnPolicy) vs true state.

Usage::

    python -m benchmarks.sac_latent [--tasks reacher cheetah] [--seeds 0 1]
        [--steps reacher=100000 cheetah=50000 | --steps 5000] [--eval-every 5000] [--checkpoint-every 10000]

Every row is one SAC run with the same simulator, reward, number of environment steps,
seed and SAC hyper-parameters (1 gradient step per env step, replay = the run's env steps up
to 1e6); only the observation differs: ``latent`` (pooled TC-WM latent), ``latent_task``
(its task part, ``--latent task``), ``embedding``, ``pixels`` (``--frame-stack`` frames of
``--pixel-size`` px, channel-first) and ``state``. Latent rows observe the task's default
checkpoint and carry its header digest (``world_model``, also in their key and run folder), so
rows of a rebuilt checkpoint are new rows, never pooled with the old one's. Finished runs are reused when re-run, and
an interrupted run continues from its last checkpoint (``agents.sac``, every
``--checkpoint-every`` env steps). Each row records its cost (``wall_s``, summed over resumed
sessions, and ``s_per_1k_steps``) and the load average at its start and end (after the
``--quiet-wait`` guard). Outputs ``benchmarks/results/sac_latent.{csv,md}`` (final
deterministic return per run), ``sac_latent_summary.{csv,md}`` (mean ± std over seeds) and
``sac_latent.png`` (learning curves). Pixel replay buffers are large: ``9 x 84 x 84`` bytes
per observation, stored twice per transition (about 13 GB at 100k steps), and each
checkpoint writes the whole buffer.
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

import numpy as np

from benchmarks.common import (RESULTS, QuietGuard, add_quiet_args, group_rows, keep_row, kept_row, kept_rows,
                               mean_std, stamp, write_results)

OBS = ["latent", "latent_task", "embedding", "pixels", "state"]
OBS_CONFIG = {"latent_task": {"obs": "latent", "latent": "task"}}
"""Observation kinds that are not an ``agents.sac --obs`` value of the same name."""
DEFAULT_STEPS = {"reacher": 100_000, "cheetah": 50_000}
MAX_BUFFER = 1_000_000


def parse_steps(values: list[str], tasks: list[str]) -> dict[str, int]:
    """Env steps per task from ``--steps``: ``N`` sets every task, ``TASK=N`` one task (later wins).

    Raises:
        ValueError: a malformed entry, or a task left without a budget.
    """
    steps: dict[str, int] = {}
    for v in values:
        task, sep, n = v.rpartition("=")
        if not n.isdigit() or int(n) < 1 or (sep and not task):
            raise ValueError(f"--steps {v!r}: expected N or TASK=N with N >= 1")
        steps.update({task: int(n)} if sep else dict.fromkeys(tasks, int(n)))
    if missing := [t for t in tasks if t not in steps]:
        raise ValueError(f"no --steps for {', '.join(missing)}: pass --steps {missing[0]}=N (or --steps N for all)")
    return steps


def world_model_of(task: str) -> str:
    """Header digest of the checkpoint ``task``'s latent observations come from (the default one).

    Raises:
        FileNotFoundError: the task has no default checkpoint (the message names the command).
    """
    from tcwm_gym.envs.model_source import default_checkpoint
    from tcwm_gym.world_model.checkpoint import header_digest, read_header

    path = default_checkpoint(task)
    if not path.is_file():
        raise FileNotFoundError(f"no default checkpoint {path}: build it with `tcwm build-default {task}`")
    return header_digest(read_header(path), length=12)


def run_name(task: str, obs: str, seed: int, steps: int, world_model: str | None) -> str:
    """Key of a kept row and name of its run folder; latent rows name their world model."""
    return f"{task}-{obs}-s{seed}-{steps}steps" + (f"-wm{world_model}" if world_model else "")


def run_one(task: str, obs: str, seed: int, steps: int, args: argparse.Namespace) -> dict:
    from agents.sac import SACConfig, train_sac

    obs_kw = OBS_CONFIG.get(obs, {"obs": obs})
    # A latent row is only comparable with rows of the same world model: a rebuilt default
    # checkpoint starts new rows instead of reusing (or resuming) the old model's.
    wm = world_model_of(task) if obs_kw["obs"] == "latent" else None
    key = run_name(task, obs, seed, steps, wm)
    if (row := kept_row("sac_latent", key)) is not None:
        return row
    out = Path(args.work_dir) / task / key.removeprefix(f"{task}-")
    done = out / "bench.json"
    if done.exists():  # a finished run whose kept row was removed
        row = json.loads(done.read_text())
        keep_row("sac_latent", key, row)
        return row
    frame_stack = args.frame_stack if obs == "pixels" else 1
    settings = dict(env_steps=steps, episode_steps=args.episode_steps, eval_every=args.eval_every,
                    eval_episodes=args.eval_episodes, learning_starts=min(1000, steps // 5),
                    buffer_size=min(steps, MAX_BUFFER), gradient_steps=args.gradient_steps, batch_size=256,
                    learning_rate=3e-4)
    if obs_kw["obs"] in ("latent", "embedding"):  # the frozen encoder runs on every step of these
        settings["encoder_backend"] = args.encoder_backend
    sac_kw = ("eval_every", "eval_episodes", "learning_starts", "buffer_size", "gradient_steps", "batch_size",
              "learning_rate")
    cfg = SACConfig(task=task, **obs_kw, seed=seed, total_steps=steps, out=str(out), progress=False,
                    max_episode_steps=args.episode_steps, checkpoint_every=args.checkpoint_every,
                    pixel_size=args.pixel_size, frame_stack=frame_stack, encoder_backend=args.encoder_backend,
                    **{k: settings[k] for k in sac_kw})
    if obs == "pixels":
        settings.update(pixel_size=args.pixel_size, frame_stack=frame_stack)
    with QuietGuard.from_args(args).section(threads=1) as timing:
        res = train_sac(cfg)
    wall_s = res["wall_s"]  # the run's own clock, summed over resumed sessions
    row = {"task": task, "obs": obs, "world_model": wm or "", "seed": seed, "env_steps": steps,
           "final_return": res["final_return"],
           "curve": json.dumps(res["curve"]), "wall_s": wall_s, "s_per_1k_steps": wall_s / steps * 1000,
           "resumed_from": res["resumed_from"],
           **{**stamp(seed, **settings, sac="sb3-defaults"), **timing}}  # the guard's load columns (start, end) win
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
        panel = [r for r in rows if (r["task"], r["env_steps"]) == (task, steps_total)]
        lines = sorted({(r["obs"], r.get("world_model", "")) for r in panel},
                       key=lambda k: (OBS.index(k[0]), k[1]))
        for j, (obs, wm) in enumerate(lines):
            curves = [json.loads(r["curve"]) for r in panel if (r["obs"], r.get("world_model", "")) == (obs, wm)]
            n = min(len(c) for c in curves)
            steps = [c["step"] for c in curves[0][:n]]
            vals = np.array([[c["return_mean"] for c in cur][:n] for cur in curves])
            label = f"{obs} ({len(curves)})" + (f" wm {wm[:6]}" if wm else "")
            ax.plot(steps, vals.mean(0), label=label, color=f"C{j}")
            ax.fill_between(steps, vals.mean(0) - vals.std(0), vals.mean(0) + vals.std(0), color=f"C{j}", alpha=0.2)
        ax.set_title(f"{task}: SAC eval return (seeds per line)", fontsize=10)
        ax.set_xlabel("env steps")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=list(DEFAULT_STEPS), help="DMC tasks")
    p.add_argument("--obs", nargs="+", default=OBS, choices=OBS, help="observation kinds")
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1], help="seeds")
    p.add_argument("--steps", nargs="+", default=[f"{t}={n}" for t, n in DEFAULT_STEPS.items()],
                   help="environment steps per run: N for every task, or TASK=N entries (equal for all observations)")
    p.add_argument("--episode-steps", type=int, default=250, help="episode length (task steps, action repeat 2)")
    p.add_argument("--eval-every", type=int, default=5000, help="evaluate every this many env steps")
    p.add_argument("--eval-episodes", type=int, default=5, help="episodes per evaluation")
    p.add_argument("--gradient-steps", type=int, default=1, help="SAC gradient steps per env step (every observation)")
    p.add_argument("--checkpoint-every", type=int, default=10_000,
                   help="save model + replay buffer every this many env steps (resume point; 0: never)")
    p.add_argument("--pixel-size", type=int, default=84, help="frame side for the pixels observation")
    p.add_argument("--frame-stack", type=int, default=3, help="frames stacked for the pixels observation")
    p.add_argument("--encoder-backend", default="onnxruntime", choices=["torch", "onnxruntime"],
                   help="frozen-encoder backend of the latent / embedding observations (same tokens within 1e-4)")
    p.add_argument("--work-dir", default="runs/bench-sac", help="run folders (not committed)")
    add_quiet_args(p)
    args = p.parse_args(argv)
    try:
        steps = parse_steps(args.steps, args.tasks)
    except ValueError as exc:
        p.error(str(exc))
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    for task in args.tasks:
        for seed in args.seeds:
            for obs in args.obs:
                row = run_one(task, obs, seed, steps[task], args)
                logging.info("%s %s seed %d: final return %.1f", task, obs, seed, row["final_return"])
                _write(kept_rows("sac_latent", order=_order))  # every kept row, current after each run


def _span(values: list[float]) -> str:
    """``"low–high"`` over the seeds, one decimal."""
    return f"{min(values):.1f}–{max(values):.1f}"


def _write(rows: list[dict]) -> None:
    rows = [{"world_model": "", **r} for r in rows]  # embedding, pixels and state rows have none
    cols = ["task", "obs", "world_model", "seed", "env_steps", "final_return", "wall_s", "s_per_1k_steps", "machine", "load1",
            "load1_end", "loaded", "commit", "settings"]
    write_results("sac_latent", rows, "SAC: latent vs embedding vs pixels vs state (equal env steps)",
                  notes="Rows with the same task and env_steps share simulator, reward, episode length (settings), "
                        "SAC hyper-parameters and seeds; only the observation differs. Env steps are agent steps "
                        "(action repeat 2). final_return: deterministic policy on a separate eval env. wall_s: the "
                        "run's own clock (training and evaluations, summed over resumed sessions); load1 / "
                        "load1_end: 1-min load average when it started / ended. world_model: header digest of "
                        "the checkpoint a latent row observed through (rows of different world models are "
                        "never pooled).", columns=cols)
    summ = []
    for (task, steps, obs, wm), sel in group_rows(rows, "task", "env_steps", "obs", "world_model").items():
        # Area under the learning curve: less noisy than the last evaluation alone.
        auc = [np.mean([c["return_mean"] for c in json.loads(r["curve"])]) for r in sel]
        final = [r["final_return"] for r in sel]
        # The seed ranges are what a "better" needs: two observations differ only where they do not overlap.
        summ.append({"task": task, "env_steps": steps, "obs": obs, "world_model": wm, "seeds": len(sel),
                     "return": mean_std(final, digits=1), "return_range": _span(final),
                     "curve_mean_return": mean_std(auc, digits=1), "curve_mean_range": _span(auc),
                     "wall_s_mean": float(np.mean([r["wall_s"] for r in sel])),
                     "s_per_1k_steps_mean": float(np.mean([r["wall_s"] for r in sel])) / steps * 1000})
    write_results("sac_latent_summary", summ, "SAC final return, mean ± std over seeds",
                  notes="return: the last evaluation; curve_mean_return: the mean over all evaluations of the run "
                        "(area under the learning curve), then mean ± std over seeds; *_range: lowest–highest "
                        "seed.")
    plot(rows, RESULTS / "sac_latent.png")


if __name__ == "__main__":
    main()
