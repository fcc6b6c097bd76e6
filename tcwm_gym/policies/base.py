"""Behaviour policies that generate the offline datasets.

A policy sees the whole :class:`~tcwm_gym.tasks.Task` (scripted demonstrations need the
object poses) and returns one normalised action in ``[-1, 1]`` per step. Policies are
seeded per episode through ``reset`` so that a dataset is reproducible regardless of
how episodes are spread over worker processes.
"""

from __future__ import annotations

import abc

import numpy as np

from tcwm_gym.tasks.base import Task

__all__ = ["Policy", "RandomPolicy"]


class Policy(abc.ABC):
    """A behaviour policy for one task."""

    name: str = "policy"

    @abc.abstractmethod
    def reset(self, task: Task, rng: np.random.Generator) -> None:
        """Prepare for a new episode (called right after ``task.reset``)."""

    @abc.abstractmethod
    def act(self, task: Task) -> np.ndarray:
        """Return the next normalised action, ``float32`` ``(action_dim,)``."""

    def accept(self, episode_return: float, success: bool | None) -> bool:
        """Whether a finished episode is kept in the dataset (default: always)."""
        return True

    def dataset_filter(self, returns: np.ndarray) -> np.ndarray | None:
        """A keep-mask over all accepted episodes' returns, applied when the file is finalised.

        ``None`` (the default) keeps every episode; the DMC experts apply the paper's
        return filter here, which needs the median of the whole collection.
        """
        return None


class RandomPolicy(Policy):
    """Uniform random actions in ``[-1, 1]``, optionally held for ``repeat`` steps.

    Holding an action for a few steps gives random trajectories that travel further,
    as in DINO-WM's random datasets.
    """

    name = "random"

    def __init__(self, repeat: int = 1) -> None:
        if repeat < 1:
            raise ValueError(f"repeat must be >= 1, got {repeat}")
        self.repeat = repeat
        self._rng = np.random.default_rng(0)
        self._count = 0
        self._action: np.ndarray | None = None

    def reset(self, task: Task, rng: np.random.Generator) -> None:
        self._rng = rng
        self._count = 0
        self._action = None

    def act(self, task: Task) -> np.ndarray:
        if self._action is None or self._count % self.repeat == 0:
            self._action = self._rng.uniform(-1.0, 1.0, task.spec.action_dim).astype(np.float32)
        self._count += 1
        return self._action.copy()
