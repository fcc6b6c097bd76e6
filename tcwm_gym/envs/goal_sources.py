"""Where a planning episode's goal (and optionally its start) come from.

Helpers of :class:`~tcwm_gym.envs.planning_env.TCWMPlanningEnv`, usable on any
:class:`~tcwm_gym.tasks.base.Task`:

* :func:`sample_unreached_goal`: the task's goal sampler, redrawn while the start state
  already satisfies the goal;
* :func:`render_state`: the frame and proprio of a state, with the current state restored;
* :func:`dataset_step`: frame, proprio and state of one recorded dataset step;
* :func:`calibrate_threshold`: the default radius of the latent success test (goal images).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from tcwm_gym.tasks.base import Task

__all__ = ["GOAL_TRIES", "CALIBRATION_SEEDS", "CALIBRATION_FRACTION", "sample_unreached_goal", "render_state",
           "dataset_step", "calibrate_threshold"]

GOAL_TRIES = 20
"""Sampled goals already reached at the start are redrawn at most this many times."""
CALIBRATION_SEEDS = (10000, 10001, 10002, 10003)
"""Start states whose latent spread sets the default ``distance_threshold``."""
CALIBRATION_FRACTION = 0.1
"""Default threshold = this fraction of the median start-to-start latent distance."""


def sample_unreached_goal(task: Task, rng: np.random.Generator, tries: int = GOAL_TRIES) -> np.ndarray:
    """A goal from ``task.sample_goal(rng)`` that the current state does not already satisfy.

    Samplers that roll out from the current state (DMC, Push-T) or draw any free cell
    (PointMaze) can return a goal within the success radius; such an episode would count
    as solved with zero actions, so it is redrawn (up to ``tries`` times).

    Raises:
        RuntimeError: every draw was already reached.
    """
    for _ in range(tries):
        goal = task.sample_goal(rng)
        if not task.is_success(goal):
            return goal
    raise RuntimeError(f"{task.spec.name}: {tries} sampled goals were all reached at the start; "
                       "the task's success threshold is too loose for its goal sampler")


def render_state(task: Task, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(frame, proprio)`` of ``state``; the task's current state is restored afterwards."""
    current = task.get_state()
    try:
        task.set_state(state)
        return task.render().copy(), task.proprio().copy()
    finally:
        task.set_state(current)


def dataset_step(task: Task, where: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(frame, proprio, state)`` of step ``t`` of episode ``e`` of a dataset, ``where = (path, e, t)``.

    Raises:
        ValueError: a malformed ``where``, a dataset of another task, or a step out of range.
    """
    from tcwm_gym.data.dataset import OfflineDataset

    if not isinstance(where, (tuple, list)) or len(where) != 3:
        raise ValueError(f"goal_from_dataset must be (path, episode, step), got {where!r}")
    path, episode, step = where
    with OfflineDataset(Path(path)) as ds:
        if ds.task != task.spec.name:
            raise ValueError(f"dataset {path} holds task {ds.task!r}, not {task.spec.name!r}")
        ep = ds.episode(int(episode), keys=("rgb", "proprio", "states"))
    t = int(step)
    if not -len(ep["rgb"]) <= t < len(ep["rgb"]):
        raise ValueError(f"step {t} out of range for episode {episode} of length {len(ep['rgb'])}")
    return ep["rgb"][t], ep["proprio"][t], np.asarray(ep["states"][t], dtype=np.float64)


def calibrate_threshold(task: Task, wm: Any) -> float:
    """The default latent success radius: ``CALIBRATION_FRACTION`` x the median pooled-latent
    distance between the start frames of the ``CALIBRATION_SEEDS`` (a scale-free "10 % of a
    typical start-to-start distance"). Resets the task."""
    frames, props = [], []
    for s in CALIBRATION_SEEDS:
        task.reset(seed=s)
        frames.append(task.render().copy())
        props.append(task.proprio().copy())
    z = wm.pooled(wm.encode(np.stack(frames), np.stack(props))).cpu().numpy()
    dists = [np.linalg.norm(z[i] - z[j]) for i in range(len(z)) for j in range(i + 1, len(z))]
    return max(float(CALIBRATION_FRACTION * np.median(dists)), 1e-6)
