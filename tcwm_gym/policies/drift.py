"""Drifting random walks for the 2-D navigation tasks (Wall, PointMaze), after DINO-WM's Wall data.

DINO-WM's Wall trajectories move along one noisy heading each (a per-trajectory bias angle plus
per-step angle noise), so the dot runs into walls and keeps pressing against them or sliding
along them. A uniform random action re-drawn every few steps (:class:`RandomPolicy`, this
package's first Wall recipe) rarely pushes against a wall for more than one model step, and a
model trained on it predicts the dot passing *through* the wall after two or three model steps
of sustained pushing (``benchmarks/wall_contact.py``): exactly what a planner searching for a
shortcut exploits.

:class:`DriftPolicy` draws a heading and a speed per segment of ``segment`` steps and adds
Gaussian angle noise per step; with probability ``p_random`` an episode is the old uniform
random walk instead, so the dataset keeps its jittery, direction-changing motion too. The branch
is drawn from the episode's rng in :meth:`reset`, so a dataset is reproducible.

Example:
    >>> import numpy as np
    >>> from tcwm_gym.tasks import make_task
    >>> task = make_task("wall"); task.reset(seed=0)
    >>> pol = DriftPolicy(task="wall", p_random=0.0); pol.reset(task, np.random.default_rng(0))
    >>> a, b = pol.act(task), pol.act(task)
    >>> bool(np.dot(a, b) > 0)   # consecutive actions share a heading
    True
"""

from __future__ import annotations

import numpy as np

from tcwm_gym.policies.base import Policy, RandomPolicy
from tcwm_gym.tasks.base import Task

__all__ = ["DriftPolicy", "DRIFT_TASKS"]

DRIFT_TASKS = ("wall", "pointmaze")
"""Tasks with a 2-D planar velocity / force action the drift applies to."""


class DriftPolicy(Policy):
    """Per segment one heading and speed, with Gaussian angle noise per step; or a random episode.

    Args:
        task: the task name; one of :data:`DRIFT_TASKS`.
        segment: steps between re-drawn headings (DINO-WM keeps one per trajectory).
        angle_noise: std of the per-step angle noise in radians (DINO-WM: 0.2).
        speed: ``(low, high)`` of the uniform per-segment speed, as a fraction of the full action.
        p_random: probability that an episode is a uniform random walk instead.
        random_repeat: steps the random branch holds each action.
    """

    name = "drift"

    def __init__(self, task: str = "wall", segment: int = 25, angle_noise: float = 0.2,
                 speed: tuple[float, float] = (0.5, 1.0), p_random: float = 0.5, random_repeat: int = 4) -> None:
        if task not in DRIFT_TASKS:
            raise ValueError(f"the drift policy is for {', '.join(DRIFT_TASKS)}, not {task!r}; use --policy random")
        if segment < 1 or angle_noise < 0 or not 0.0 < speed[0] <= speed[1] <= 1.0 or not 0.0 <= p_random <= 1.0:
            raise ValueError(f"need segment >= 1, angle_noise >= 0, 0 < speed low <= high <= 1 and p_random in [0, 1]; "
                             f"got {segment}, {angle_noise}, {speed}, {p_random}")
        self.segment, self.angle_noise, self.speed, self.p_random = int(segment), float(angle_noise), speed, p_random
        self.random = RandomPolicy(repeat=random_repeat)
        self.choice = "drift"
        self._rng = np.random.default_rng(0)
        self._count, self._heading, self._speed = 0, 0.0, 1.0

    def reset(self, task: Task, rng: np.random.Generator) -> None:
        self._rng = rng
        self._count = 0
        self.choice = "random" if rng.random() < self.p_random else "drift"
        if self.choice == "random":
            self.random.reset(task, rng)

    def act(self, task: Task) -> np.ndarray:
        if self.choice == "random":
            return self.random.act(task)
        if self._count % self.segment == 0:
            self._heading = float(self._rng.uniform(0.0, 2.0 * np.pi))
            self._speed = float(self._rng.uniform(*self.speed))
        self._count += 1
        angle = self._heading + self._rng.normal(0.0, self.angle_noise)
        return (self._speed * np.array([np.cos(angle), np.sin(angle)])).astype(np.float32)
