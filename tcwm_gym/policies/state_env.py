"""A minimal Gymnasium env over a :class:`~tcwm_gym.tasks.Task` that observes true state.

Used to train the state-based SAC experts behind the DMC datasets: the observation is
the task's proprio vector (``float32``), the action the task's normalised action, the
reward the task reward, and the episode is truncated after ``max_steps``. No frames are
rendered, so training runs at simulator speed.

Example:
    >>> from gymnasium.utils.env_checker import check_env
    >>> env = TaskStateEnv("reacher")
    >>> check_env(env, skip_render_check=True)
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape
    (6,)
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from tcwm_gym.tasks.base import Task
from tcwm_gym.tasks.registry import make_task

__all__ = ["TaskStateEnv"]


class TaskStateEnv(gym.Env):
    """Gymnasium view of a task with the proprio vector as observation.

    Args:
        task: a task id (built with :func:`~tcwm_gym.tasks.make_task`) or a task object.
        max_steps: truncation length; defaults to ``task.spec.max_steps``.
        **task_kwargs: passed to ``make_task`` when ``task`` is an id.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, task: str | Task, max_steps: int | None = None, **task_kwargs: Any) -> None:
        super().__init__()
        self.task = make_task(task, **task_kwargs) if isinstance(task, str) else task
        spec = self.task.spec
        self.max_steps = int(max_steps if max_steps is not None else spec.max_steps)
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {max_steps}")
        self.observation_space = gym.spaces.Box(
            -np.inf, np.inf, shape=(spec.proprio_dim,), dtype=np.float32
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(spec.action_dim,), dtype=np.float32)
        self._steps = 0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        # The task seed comes from the env's own generator, so an unseeded reset after a
        # seeded one continues a reproducible stream of episodes.
        self.task.reset(seed=int(self.np_random.integers(2**31 - 1)))
        self._steps = 0
        return self._obs(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        result = self.task.step(np.asarray(action, dtype=np.float64))
        self._steps += 1
        truncated = self._steps >= self.max_steps and not result.terminated
        return self._obs(), float(result.reward), bool(result.terminated), truncated, dict(
            result.info
        )

    def _obs(self) -> np.ndarray:
        # A fresh array each call: check_env rejects a reused output buffer.
        return np.array(self.task.proprio(), dtype=np.float32)

    def close(self) -> None:
        self.task.close()
