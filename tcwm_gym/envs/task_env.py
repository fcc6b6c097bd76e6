"""A plain Gymnasium environment over one :class:`~tcwm_gym.tasks.base.Task`.

Observations are the raw frame and proprio, ``{"pixels": uint8 (S, S, 3), "proprio":
float32 (P,)}``; actions are normalised to ``[-1, 1]``. This is the env the latent
wrappers sit on, and on its own the pixel/state baselines' env (``TCWMTask-<Name>-v0``).

Truncation is done *here*, at ``max_episode_steps`` (default: the task's
``spec.max_steps``), not by Gymnasium's ``TimeLimit``: the env truncates the same way
whether it is built by ``gym.make``, ``gym.make_vec`` or directly.

Example:
    >>> env = TaskEnv("wall", image_size=32)
    >>> obs, info = env.reset(seed=0)
    >>> obs["pixels"].shape, obs["proprio"].dtype
    ((32, 32, 3), dtype('float32'))
    >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from tcwm_gym.tasks.base import Task
from tcwm_gym.tasks.registry import make_task

__all__ = ["TaskEnv"]

_SEED_HIGH = 2**31 - 1


class TaskEnv(gym.Env):
    """Gymnasium env emitting ``{"pixels", "proprio"}`` from a task's fixed camera.

    Args:
        task: a task id (see :func:`~tcwm_gym.tasks.task_names`) or a built :class:`Task`.
        image_size: side of the rendered frame (default: the task's own default); only
            for a task id.
        max_episode_steps: steps after which ``truncated`` is ``True`` (default: the
            task's ``spec.max_steps``).
        render_mode: ``None`` or ``"rgb_array"`` (``render()`` returns the current frame).
        **task_kwargs: further options of the task constructor (e.g.
            ``terminate_on_success=False`` for robosuite).

    ``reset(seed=s)`` resets the task with seed ``s`` (so it starts where
    ``task.reset(seed=s)`` does); ``reset()`` without a seed draws the task's seed from
    ``self.np_random``. ``info`` holds the simulator's own fields plus ``is_success`` where
    the task has an intrinsic success test (``spec.intrinsic_success``).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, task: str | Task = "wall", image_size: int | None = None,
                 max_episode_steps: int | None = None, render_mode: str | None = None,
                 **task_kwargs: Any) -> None:
        if isinstance(task, Task):
            if image_size is not None and image_size != task.spec.image_size:
                raise ValueError(
                    f"image_size={image_size} differs from the given task's {task.spec.image_size}; "
                    "pass a task id instead of a built task to choose the size"
                )
            if task_kwargs:
                raise ValueError(f"task options {sorted(task_kwargs)} need a task id, not a built task")
            self.task = task
        else:
            if image_size is not None:
                task_kwargs["image_size"] = int(image_size)
            self.task = make_task(task, **task_kwargs)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        spec = self.task.spec
        self.max_episode_steps = int(max_episode_steps if max_episode_steps is not None else spec.max_steps)
        if self.max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be >= 1, got {max_episode_steps}")
        s = spec.image_size
        self.action_space = spaces.Box(-1.0, 1.0, (spec.action_dim,), dtype=np.float32)
        self.observation_space = spaces.Dict({
            "pixels": spaces.Box(0, 255, (s, s, 3), dtype=np.uint8),
            "proprio": spaces.Box(-np.inf, np.inf, (spec.proprio_dim,), dtype=np.float32),
        })
        self.elapsed_steps = 0
        self._needs_reset = True

    # -- gymnasium API -----------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        task_seed = int(seed) if seed is not None else int(self.np_random.integers(_SEED_HIGH))
        self.task.reset(seed=task_seed)
        self.elapsed_steps = 0
        self._needs_reset = False
        return self._observation(), self._success_info({})

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if self._needs_reset:
            raise gym.error.ResetNeeded("call reset() before step()")
        result = self.task.step(np.asarray(action, dtype=np.float32))
        self.elapsed_steps += 1
        truncated = self.elapsed_steps >= self.max_episode_steps
        info = self._success_info(dict(result.info))
        return self._observation(), float(result.reward), bool(result.terminated), bool(truncated), info

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        return np.array(self.task.render(), dtype=np.uint8, copy=True)

    def close(self) -> None:
        self.task.close()
        super().close()

    # -- helpers -------------------------------------------------------------------
    @property
    def task_name(self) -> str:
        """The task id (``spec.name``)."""
        return self.task.spec.name

    def _observation(self) -> dict[str, np.ndarray]:
        # Fresh arrays every call: callers (replay buffers, check_env) may keep or mutate them.
        return {
            "pixels": np.array(self.task.render(), dtype=np.uint8, copy=True),
            "proprio": np.array(self.task.proprio(), dtype=np.float32, copy=True),
        }

    def _success_info(self, info: dict[str, Any]) -> dict[str, Any]:
        if self.task.spec.intrinsic_success:
            info["is_success"] = bool(self.task.is_success(None))
        return info
