"""Does a Wall world model keep the dot out of the wall? Open-loop rollouts of sustained pushing.

Usage::

    python -m benchmarks.wall_contact --checkpoints A.safetensors B.safetensors --labels random drift

A planner searching thousands of action sequences finds the ones its model gets wrong. On Wall
the costly mistake is the dot passing through the dividing wall, which turns a goal in the other
room into a straight line. Each case starts ``n`` seeded dots at rest and applies one action for
``K`` model steps; the truth comes from the simulator, the prediction from the model's proprio
head (``wm.rollout(..., return_proprio=True)``) from the first frame alone:

* ``push_left`` / ``push_right``: dots within 4.4 units of the wall, outside the door's rows,
  pushed into it (the truth stops at the wall face);
* ``slide``: pushed into the wall at an angle (the truth slides along it);
* ``free``: far from any wall, moving slowly (the control: nothing to collide with).

A row per (label, case) holds the mean |predicted − true| x per model step and the fraction of
dots whose x error exceeds ``2`` units (the dot's radius) at the last step; kept per label in
``results/wall_contact_runs/`` and drawn in ``results/wall_contact.png``.

``--datasets PATH... --dataset-labels LABEL...`` measures how much wall contact a Wall dataset
holds (``results/wall_contact_data.{csv,md}``): the fraction of frames with the dot at a face of
the dividing wall, and of episodes with at least ``PRESSED`` consecutive such frames.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from benchmarks.common import RESULTS, keep_row, kept_rows, stamp, write_results

NAME = "wall_contact"
DATA_NAME = "wall_contact_data"
PRESSED = 15
"""Consecutive frames at the wall face that count as an episode pressing against it (3 model steps)."""
K = 5
ERROR_UNITS = 2.0
_OUTSIDE_DOOR = ((5.0, 20.0), (40.0, 59.0))
CASES: dict[str, tuple[tuple[float, float], Sequence[tuple[float, float]], tuple[float, float]]] = {
    "push_left": ((35.6, 40.0), _OUTSIDE_DOOR, (-1.0, 0.0)),
    "push_right": ((24.0, 28.4), _OUTSIDE_DOOR, (1.0, 0.0)),
    "slide": ((35.6, 40.0), ((40.0, 59.0),), (-1.0, -0.3)),
    "free": ((50.0, 59.0), _OUTSIDE_DOOR, (-0.2, 0.0)),
}
"""case -> (x range of the start, y ranges of the start, the action held for K model steps)."""


def true_rollouts(task: Any, case: str, n: int, frameskip: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Start frames, proprio and simulator xy after each of ``K`` model steps for one case."""
    xs, ys, act = CASES[case]
    rng = np.random.default_rng(seed)
    frames, props, xy = [], [], []
    for _ in range(n):
        y_lo, y_hi = ys[int(rng.integers(len(ys)))]
        task.set_state(np.array([rng.uniform(*xs), rng.uniform(y_lo, y_hi), 0.0, 0.0]))
        frames.append(task.render())
        props.append(task.proprio())
        path = []
        for _ in range(K):
            for _ in range(frameskip):
                task.step(np.asarray(act, np.float32))
            path.append(task.get_state()[:2].copy())
        xy.append(path)
    return {"frames": np.stack(frames), "proprio": np.stack(props), "xy": np.stack(xy),
            "actions": np.tile(np.asarray(act, np.float32), (n, K, frameskip)).reshape(n, K, -1)}


def case_errors(wm: Any, truth: dict[str, np.ndarray]) -> dict[str, Any]:
    """Per-step mean |x error| and the fraction of rollouts off by more than ``ERROR_UNITS`` at step K."""
    import torch

    with torch.inference_mode():
        z = wm.encode(truth["frames"], truth["proprio"])
        _, prop = wm.rollout(z[:, None], torch.as_tensor(truth["actions"]), return_proprio=True)
    err = np.abs(prop[:, :, 0].cpu().numpy() - truth["xy"][:, :, 0])
    return {"x_error_per_step": err.mean(0).round(3).tolist(), "x_error_last": float(err[:, -1].mean()),
            "frac_off_last": float((err[:, -1] > ERROR_UNITS).mean())}


def run_checkpoint(path: str | Path, label: str, n: int = 100, seed: int = 0) -> list[dict[str, Any]]:
    """All cases for one Wall checkpoint: one row each."""
    from tcwm_gym.tasks import make_task
    from tcwm_gym.world_model import load_world_model

    wm = load_world_model(path)
    if wm.task != "wall":
        raise ValueError(f"{path} is a {wm.task} checkpoint; the wall-contact check needs a wall one")
    task = make_task("wall", image_size=int(wm.header["image_size"]))
    task.reset(seed=seed)
    rows = []
    for case in CASES:
        truth = true_rollouts(task, case, n, wm.frameskip, seed)
        rows.append({"label": label, "case": case, **case_errors(wm, truth), "n": n, "K": K,
                     "checkpoint": str(path), "dataset_policy": wm.header.get("train", {}).get(
                         "dataset_meta", {}).get("policy"), **stamp(seed, n=n, K=K)})
    return rows


def dataset_contact(path: str | Path, label: str) -> dict[str, Any]:
    """Wall-contact statistics of one Wall dataset (frames at the dividing wall's faces)."""
    from tcwm_gym.data.dataset import OfflineDataset
    from tcwm_gym.tasks.wall import DOT_RADIUS, WALL_HALF_WIDTH, WALL_X

    faces = (WALL_X - WALL_HALF_WIDTH - DOT_RADIUS, WALL_X + WALL_HALF_WIDTH + DOT_RADIUS)
    at_face, pressed = [], []
    with OfflineDataset(path) as ds:
        if ds.task != "wall":
            raise ValueError(f"{path} is a {ds.task} dataset; the wall-contact statistics need a wall one")
        policy = ds.summary().get("policy")
        for i in range(len(ds)):
            x = ds.episode(i, keys=("states",))["states"][:, 0]
            at = (np.abs(x - faces[0]) < 1e-6) | (np.abs(x - faces[1]) < 1e-6)
            at_face.append(at.mean())
            longest = run = 0
            for a in at:
                run = run + 1 if a else 0
                longest = max(longest, run)
            pressed.append(longest >= PRESSED)
        episodes, frames = len(ds), ds.num_frames
    return {"label": label, "policy": policy, "episodes": episodes, "frames": frames,
            "frames_at_wall_face": float(np.mean(at_face)), f"episodes_pressed_{PRESSED}": float(np.mean(pressed)),
            "dataset": str(path), **stamp(None)}


def plot(rows: list[dict[str, Any]], path: Path) -> Path:
    """x error vs model step, one panel per case, one line per label."""
    from tcwm_gym.evaluation.figures import new_figure, save_figure

    fig = new_figure(9.0, 2.6)
    for i, case in enumerate(CASES):
        ax = fig.add_subplot(1, len(CASES), i + 1)
        for r in (r for r in rows if r["case"] == case):
            ax.plot(range(1, K + 1), r["x_error_per_step"], marker="o", ms=3, label=r["label"])
        ax.set_title(case, fontsize=8)
        ax.set_xlabel("model step", fontsize=7)
        ax.tick_params(labelsize=6)
        if i == 0:
            ax.set_ylabel("mean |x error| (units)", fontsize=7)
            ax.legend(fontsize=6)
    fig.subplots_adjust(left=0.07, right=0.99, bottom=0.18, top=0.88, wspace=0.3)
    return save_figure(fig, path)


def main(argv: Sequence[str] | None = None) -> list[dict[str, Any]]:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--checkpoints", nargs="*", default=[], help="Wall checkpoints")
    p.add_argument("--labels", nargs="*", default=[], help="one label per checkpoint")
    p.add_argument("--datasets", nargs="*", default=[], help="Wall datasets whose wall contact is measured")
    p.add_argument("--dataset-labels", nargs="*", default=[], help="one label per dataset")
    p.add_argument("--n", type=int, default=100, help="dots per case")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    if len(args.labels) != len(args.checkpoints) or len(args.dataset_labels) != len(args.datasets):
        raise SystemExit(f"{len(args.checkpoints)} checkpoints / {len(args.datasets)} datasets but "
                         f"{len(args.labels)} / {len(args.dataset_labels)} labels; give one label each")
    for path, label in zip(args.datasets, args.dataset_labels):
        keep_row(DATA_NAME, label, dataset_contact(path, label))
    if args.datasets:
        write_results(DATA_NAME, kept_rows(DATA_NAME), "Wall datasets: how often the dot presses against the wall",
                      notes=f"frames_at_wall_face: fraction of frames with the dot's centre on a face of the "
                            f"dividing wall; episodes_pressed_{PRESSED}: fraction of episodes with at least "
                            f"{PRESSED} consecutive such frames.")
    if not args.checkpoints:
        return []
    for path, label in zip(args.checkpoints, args.labels):
        keep_row(NAME, label, {"rows": run_checkpoint(path, label, args.n, args.seed)})
    rows = [r for kept in kept_rows(NAME) for r in kept["rows"]]
    write_results(NAME, rows, "Wall: open-loop x error while pushing into the wall (model vs simulator)",
                  columns=["label", "case", "x_error_per_step", "x_error_last", "frac_off_last", "n", "K",
                           "dataset_policy", "checkpoint", "machine", "load1", "seed", "commit"],
                  notes=f"x error = |predicted − true| x of the dot after each of {K} model steps with one action "
                        f"held (proprio head, from the first frame alone); frac_off_last = fraction of the n dots "
                        f"off by more than {ERROR_UNITS} units (the dot's radius) at step {K}. push_left / "
                        "push_right / slide press into the dividing wall outside the door (the truth stops at, or "
                        "slides along, the wall face); free moves far from any wall.")
    plot(rows, RESULTS / f"{NAME}.png")
    return rows


if __name__ == "__main__":
    main()
