"""A goal-conditioned env in TC-WM latent space (Gymnasium-Robotics ``GoalEnv`` convention).

Observations are ``{"observation", "achieved_goal", "desired_goal"}``, each a float32
pooled latent ``(d,)``: the current frame's latent (twice) and the goal frame's latent.
The reward is a function of the two goals only (:meth:`TCWMPlanningEnv.compute_reward`,
vectorised, so HER can relabel). ``info["is_success"]`` is the *simulator's* success test
``task.is_success(goal_state)`` whenever the goal is a state; with only a goal image (and
in dream mode) it is the latent test ``||achieved - desired|| <= distance_threshold``.

Goals come from ``reset(options=...)``:

* ``{"goal_state": s}``: rendered by ``task.set_state(s)``, then the start state is restored;
* ``{"goal_image": uint8 (H, W, 3), "goal_proprio": (P,) optional}``: no goal state; without
  ``goal_proprio`` the training mean proprio is used to encode the goal;
* ``{"goal_from_dataset": (path, episode, step)}``: frame, proprio and state of a recorded step;
* nothing: ``task.sample_goal(self.np_random)`` (the evaluation protocol), redrawn while the
  start state already satisfies it.

``{"start_state": s}`` (with any of the above) starts the episode from ``s`` instead of the
seed's start, e.g. the first state of a dataset segment. ``{"start_velocity": (vx, vy)}`` keeps
the seed's start position and gives it that velocity (the point-mass tasks, whose state is
``(x, y, vx, vy)``: PointMaze, Wall), as DINO-WM's maze sampler starts its ball moving. The goal's raw proprio is kept as
:attr:`TCWMPlanningEnv.goal_proprio` for the planners' proprio cost term.

``perturb="noise"|"jitter"`` corrupts every *observed* frame before it is encoded (the paper's
test-time perturbations, :mod:`tcwm_gym.evaluation.perturb`; seeded from the episode seed), while
goal frames stay clean: a noisy camera, a clean goal image.

``distance_threshold=None`` calibrates the latent threshold once, at the first reset
(:func:`~tcwm_gym.envs.goal_sources.calibrate_threshold`: 10 % of a typical start-to-start distance).

``dream=True``: ``step`` advances the world model, not the simulator. One dream step is
one *model* step = ``frameskip`` env steps: the action ``(A,)`` is repeated ``frameskip``
times to form the model action ``(frameskip * A,)``. The observation is the predicted
latent, the reward ``compute_reward`` on it, success the latent test, and episodes are
truncated at ``max_episode_steps`` model steps (default ``ceil(spec.max_steps / frameskip)``).

Example:
    >>> env = TCWMPlanningEnv("wall", "runs/wall/best.safetensors")        # doctest: +SKIP
    >>> obs, info = env.reset(seed=99)                                       # doctest: +SKIP
    >>> futures = env.imagine(None, actions)   # actions (300, 5, fs*A) -> (300, 5, N, d)  # doctest: +SKIP
"""

from __future__ import annotations

import contextlib
import io
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from torch import Tensor

from tcwm_gym.envs.goal_sources import (CALIBRATION_FRACTION, CALIBRATION_SEEDS, calibrate_threshold, dataset_step,
                                        render_state, sample_unreached_goal)
from tcwm_gym.envs.model_source import resolve_world_model
from tcwm_gym.envs.task_env import TaskEnv
from tcwm_gym.evaluation.perturb import FramePerturber
from tcwm_gym.tasks.base import Task
from tcwm_gym.world_model.api import TCWMWorldModel

__all__ = ["TCWMPlanningEnv", "CALIBRATION_SEEDS", "CALIBRATION_FRACTION"]

_GOAL_KEYS = {"goal_image", "goal_proprio", "goal_state", "goal_from_dataset", "start_state", "start_velocity"}
_PERTURB_STREAM = 0x9E77  # mixed with the episode seed: the perturbation never replays the task's stream


def _goal_env_base() -> type:
    try:
        # gymnasium_robotics prints a version notice to stderr on import; keep logs clean.
        with contextlib.redirect_stderr(io.StringIO()):
            from gymnasium_robotics.core import GoalEnv
        return GoalEnv
    except ImportError:  # the GoalEnv convention is only a contract on the spaces
        return gym.Env


class TCWMPlanningEnv(_goal_env_base()):  # type: ignore[misc]
    """Goal reaching in the world model's latent space, for RL (HER) and planners.

    Args:
        task: task id or a built :class:`Task`.
        world_model: a loaded model, a checkpoint path, or ``None`` for the default checkpoint.
        image_size: frame size (default: the checkpoint's recorded image size).
        reward_type: ``"dense"`` (``-||a - d||``) or ``"sparse"`` (``-(||a - d|| > eps)``).
        distance_threshold: ``eps`` of the latent success test / sparse reward (default:
            calibrated at the first reset, see the module docstring).
        dream: step the world model instead of the simulator.
        max_episode_steps: truncation step (env steps; model steps in dream mode).
        render_mode: ``None`` or ``"rgb_array"``.
        device: torch device when the model is loaded here.
        perturb: ``None`` / ``"none"``, ``"noise"`` or ``"jitter"`` applied to observed frames.
        **task_kwargs: task constructor options.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, task: str | Task = "wall", world_model: TCWMWorldModel | str | Path | None = None, *,
                 image_size: int | None = None, reward_type: str = "dense",
                 distance_threshold: float | None = None, dream: bool = False,
                 max_episode_steps: int | None = None, render_mode: str | None = None,
                 device: str = "cpu", perturb: str | None = None, **task_kwargs: Any) -> None:
        if reward_type not in ("dense", "sparse"):
            raise ValueError(f"reward_type must be 'dense' or 'sparse', got {reward_type!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if distance_threshold is not None and not distance_threshold > 0:
            raise ValueError(f"distance_threshold must be > 0, got {distance_threshold}")
        name = task.spec.name if isinstance(task, Task) else str(task)
        self.wm = resolve_world_model(world_model, name, device=device)
        if image_size is None and not isinstance(task, Task) and self.wm.header.get("image_size"):
            image_size = int(self.wm.header["image_size"])
        if not isinstance(task, Task):  # step the simulator as the model's data did, unless told otherwise
            task_kwargs = {**self.wm.task_options, **task_kwargs}
        self._env = TaskEnv(task, image_size=image_size, **task_kwargs)
        self.task = self._env.task
        spec = self.task.spec
        if (spec.proprio_dim, spec.action_dim) != (int(self.wm.header["proprio_dim"]), self.wm.action_dim):
            raise ValueError(f"{spec.name} (proprio {spec.proprio_dim}, action {spec.action_dim}) does not match "
                             f"the world model's {self.wm.header['proprio_dim']}/{self.wm.action_dim}")
        self.reward_type, self.dream, self.render_mode = reward_type, bool(dream), render_mode
        self.perturb = FramePerturber(perturb)
        fs = self.wm.frameskip
        default_steps = math.ceil(spec.max_steps / fs) if self.dream else spec.max_steps
        self.max_episode_steps = int(max_episode_steps if max_episode_steps is not None else default_steps)
        if self.max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be >= 1, got {max_episode_steps}")
        self._threshold = None if distance_threshold is None else float(distance_threshold)
        d = self.wm.latent_dim
        box = spaces.Box(-np.inf, np.inf, (d,), dtype=np.float32)
        self.observation_space = spaces.Dict({"observation": box, "achieved_goal": box, "desired_goal": box})
        self.action_space = self._env.action_space
        # Per env step since reset: latents (None inside dream steps) and the actions between.
        self._hist_len = (self.wm.cfg.num_hist - 1) * fs + 1
        self._zs: list[Tensor | None] = []
        self._acts: list[np.ndarray] = []
        self._goal_z: Tensor | None = None
        self._goal_state: np.ndarray | None = None
        self._goal_proprio: np.ndarray | None = None
        self._steps = 0

    # -- goals and rewards ----------------------------------------------------------
    @property
    def distance_threshold(self) -> float | None:
        """Latent success radius (``None`` until calibrated at the first reset)."""
        return self._threshold

    @property
    def goal_state(self) -> np.ndarray | None:
        """The simulator goal state of this episode (``None`` for a goal image)."""
        return None if self._goal_state is None else self._goal_state.copy()

    @property
    def goal_proprio(self) -> np.ndarray | None:
        """The raw proprio of this episode's goal (``None`` for a goal image given without one)."""
        return None if self._goal_proprio is None else self._goal_proprio.copy()

    @property
    def goal_frame(self) -> np.ndarray | None:
        """The goal frame of this episode (``None`` before the first reset)."""
        frame = getattr(self, "_goal_frame", None)
        return None if frame is None else frame.copy()

    def compute_reward(self, achieved_goal: Any, desired_goal: Any, info: Any) -> Any:
        """Reward of (batches of) goal pairs ``(..., d)`` -> float32 ``(...)``; ``info`` is unused."""
        dist = self._distance(achieved_goal, desired_goal)
        if self.reward_type == "dense":
            r = -dist
        else:
            r = -(dist > self._require_threshold()).astype(np.float32)
        r = np.asarray(r, dtype=np.float32)
        return r[()] if r.ndim == 0 else r

    def compute_terminated(self, achieved_goal: Any, desired_goal: Any, info: dict[str, Any]) -> bool:
        """The simulator's own termination (e.g. robosuite's terminate-on-success); never in dream mode."""
        return bool(info.get("sim_terminated", False))

    def compute_truncated(self, achieved_goal: Any, desired_goal: Any, info: dict[str, Any]) -> bool:
        """Time limit: ``info["elapsed_steps"] >= max_episode_steps``."""
        return bool(info.get("elapsed_steps", 0) >= self.max_episode_steps)

    # -- latents for planners -----------------------------------------------------------
    def current_latent(self) -> Tensor:
        """The latent ``(1, N, d)`` of the current (or, in dream mode, predicted) frame."""
        self._require_reset()
        return self._zs[-1].clone()  # type: ignore[union-attr]

    def goal_latent(self) -> Tensor:
        """The unpooled goal latent ``(1, N, d)``."""
        self._require_reset()
        return self._goal_z.clone()  # type: ignore[union-attr]

    def history(self) -> tuple[Tensor, Tensor | None]:
        """The model-step history ending at the current frame.

        Returns:
            ``z_hist (1, H, N, d)`` (frames ``frameskip`` env steps apart, ``H <= num_hist``)
            and ``a_hist (1, H-1, frameskip*A)`` (``None`` when ``H == 1``).
        """
        self._require_reset()
        fs, n = self.wm.frameskip, len(self._zs)
        idx = [n - 1 - j * fs for j in range(self.wm.cfg.num_hist) if n - 1 - j * fs >= 0][::-1]
        z = torch.stack([self._zs[i] for i in idx], dim=1)  # type: ignore[misc]
        if len(idx) == 1:
            return z, None
        a = np.stack([np.concatenate(self._acts[i:i + fs]) for i in idx[:-1]])[None]
        return z, torch.as_tensor(a, dtype=torch.float32, device=z.device)

    def imagine(self, z_hist: Tensor | None, actions: Any, a_hist: Any = None, return_proprio: bool = False) -> Any:
        """Predicted latents for a batch of action sequences (``wm.rollout``).

        Args:
            z_hist: observed latents ``(B, H, N, d)``, or ``None`` for this env's current
                :meth:`history` (broadcast to the batch).
            actions: env actions grouped per model step, ``(B, K, frameskip * A)``.
            a_hist: actions between the ``z_hist`` frames ``(B, H-1, frameskip * A)``
                (ignored when ``z_hist`` is ``None``).

            return_proprio: also return the proprio head's raw predictions ``(B, K, P)``.

        Returns:
            ``(B, K, N, d)`` predicted latents (no gradients), with the proprio predictions
            when ``return_proprio``.
        """
        acts = torch.as_tensor(np.asarray(actions, dtype=np.float32) if not isinstance(actions, Tensor) else actions,
                               dtype=torch.float32)
        if acts.ndim != 3:
            raise ValueError(f"actions must be (B, K, frameskip*action_dim), got {tuple(acts.shape)}")
        if z_hist is None:
            z, ah = self.history()
            b = acts.shape[0]
            z_hist = z.expand(b, *z.shape[1:])
            a_hist = None if ah is None else ah.expand(b, *ah.shape[1:])
        return self.wm.rollout(z_hist, acts, a_hist=a_hist, return_proprio=return_proprio)

    # -- gymnasium API ----------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - _GOAL_KEYS
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; use one of {sorted(_GOAL_KEYS)}")
        if self._threshold is None:
            self._threshold = calibrate_threshold(self.task, self.wm)
        task_seed = seed if seed is not None else int(self.np_random.integers(2**31 - 1))
        self.perturb.reseed([task_seed, _PERTURB_STREAM])
        obs, _ = self._env.reset(seed=task_seed)
        if "start_state" in options:  # e.g. the first state of a dataset segment (DINO-WM's dset goals)
            self.task.set_state(np.asarray(options["start_state"], dtype=np.float64))
        if "start_velocity" in options:
            self._set_start_velocity(options["start_velocity"])
        if options.keys() & {"start_state", "start_velocity"}:  # observe the start actually set, once
            obs = {"pixels": self.task.render(), "proprio": self.task.proprio()}
        self._set_goal(options)
        self._zs, self._acts, self._steps = [self._encode(self.perturb(obs["pixels"]), obs["proprio"])], [], 0
        ag = self._pooled(self._zs[-1])
        info = self._info(ag, {}, sim_terminated=False)
        return self._obs(ag), info

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        self._require_reset()
        a = self.task.check_action(action).astype(np.float32)
        fs = self.wm.frameskip
        if self.dream:
            z_hist, a_hist = self.history()
            z = self.wm.rollout(z_hist, np.tile(a, fs)[None, None], a_hist=a_hist)[:, 0]
            self._push([None] * (fs - 1) + [z], [a] * fs)
            sim_info: dict[str, Any] = {}
            terminated = False
        else:
            obs, task_reward, terminated, _, sim_info = self._env.step(a)
            sim_info = dict(sim_info, task_reward=task_reward)
            self._push([self._encode(self.perturb(obs["pixels"]), obs["proprio"])], [a])
        self._steps += 1
        ag = self._pooled(self._zs[-1])
        info = self._info(ag, sim_info, sim_terminated=bool(terminated))
        obs_out = self._obs(ag)
        reward = float(self.compute_reward(obs_out["achieved_goal"], obs_out["desired_goal"], info))
        truncated = self.compute_truncated(ag, obs_out["desired_goal"], info)
        return obs_out, reward, bool(terminated), truncated, info

    def render(self) -> np.ndarray | None:
        """The simulator frame; in dream mode the decoded predicted frame when the checkpoint
        has a visual decoder (else the simulator's unchanged frame)."""
        if self.render_mode != "rgb_array":
            return None
        if self.dream and self._zs and self.wm.visual_decoder is not None:
            return np.array(self.wm.decode_image(self._zs[-1])[0], dtype=np.uint8, copy=True)
        return np.array(self.task.render(), dtype=np.uint8, copy=True)

    def close(self) -> None:
        self._env.close()
        super().close()

    # -- helpers ----------------------------------------------------------------------
    def _require_reset(self) -> None:
        if not self._zs:
            raise gym.error.ResetNeeded("call reset() first")

    def _require_threshold(self) -> float:
        if self._threshold is None:
            raise ValueError("the latent threshold is calibrated at the first reset(); call reset() first "
                             "or pass distance_threshold=")
        return self._threshold

    def _encode(self, frame: np.ndarray, proprio: np.ndarray) -> Tensor:
        return self.wm.encode(np.asarray(frame)[None], np.asarray(proprio, np.float32)[None])

    @staticmethod
    def _pooled(z: Tensor) -> np.ndarray:
        return np.array(z.mean(dim=-2)[0].cpu().numpy(), dtype=np.float32, copy=True)

    @staticmethod
    def _distance(a: Any, d: Any) -> np.ndarray:
        diff = np.asarray(a, dtype=np.float32) - np.asarray(d, dtype=np.float32)
        return np.linalg.norm(diff, axis=-1).astype(np.float32)

    def _obs(self, ag: np.ndarray) -> dict[str, np.ndarray]:
        return {"observation": ag.copy(), "achieved_goal": ag.copy(), "desired_goal": self._pooled(self._goal_z)}

    def _info(self, ag: np.ndarray, sim_info: dict[str, Any], sim_terminated: bool) -> dict[str, Any]:
        dist = float(self._distance(ag, self._pooled(self._goal_z)))
        if self._goal_state is not None and not self.dream:
            success = bool(self.task.is_success(self._goal_state))
        else:
            success = dist <= self._require_threshold()
        return {**sim_info, "is_success": success, "latent_distance": dist, "elapsed_steps": self._steps,
                "sim_terminated": sim_terminated}

    def _push(self, zs: list[Tensor | None], acts: list[np.ndarray]) -> None:
        self._zs = (self._zs + zs)[-self._hist_len:]
        self._acts = (self._acts + acts)[-(self._hist_len - 1):] if self._hist_len > 1 else []

    def _set_start_velocity(self, velocity: Any) -> None:
        """Give the start state ``velocity``; only for tasks whose state is ``(x, y, vx, vy)``."""
        if tuple(self.task.spec.proprio_names) != ("x", "y", "vx", "vy"):
            raise ValueError(f"reset option start_velocity needs a point-mass task with state (x, y, vx, vy) "
                             f"(pointmaze, wall); {self.task.spec.name} has {self.task.spec.proprio_names}")
        v = np.asarray(velocity, dtype=np.float64).reshape(-1)
        if v.shape != (2,):
            raise ValueError(f"reset option start_velocity must be (vx, vy), got shape {np.shape(velocity)}")
        self.task.set_state(np.concatenate([self.task.get_state()[:2], v]))

    def _set_goal(self, options: dict[str, Any]) -> None:
        """Choose this episode's goal (state and/or frame), encode it, tell the task."""
        given = [k for k in ("goal_image", "goal_state", "goal_from_dataset") if k in options]
        if len(given) > 1:
            raise ValueError(f"pass only one of goal_image / goal_state / goal_from_dataset, got {given}")
        if "goal_proprio" in options and given != ["goal_image"]:
            raise ValueError("goal_proprio goes with goal_image only")
        state: np.ndarray | None = None
        if "goal_image" in options:
            frame = options["goal_image"]
            proprio = options.get("goal_proprio")
            if proprio is None:  # the standardised zero: the training data's mean proprio
                proprio = self.wm.proprio_norm.mean
        elif "goal_from_dataset" in options:
            frame, proprio, state = dataset_step(self.task, options["goal_from_dataset"])
        elif "goal_state" in options:
            state = np.asarray(options["goal_state"], dtype=np.float64)
            frame, proprio = render_state(self.task, state)
        else:
            state = sample_unreached_goal(self.task, self.np_random)
            frame, proprio = render_state(self.task, state)
        self._goal_state = state
        # Kept for the planners' proprio cost term; unknown for a goal image given without one.
        known = "goal_image" not in options or options.get("goal_proprio") is not None
        self._goal_proprio = np.array(proprio, dtype=np.float32, copy=True) if known else None
        self._goal_frame = np.array(frame, dtype=np.uint8, copy=True)
        self._goal_z = self._encode(frame, proprio)
        if hasattr(self.task, "set_goal"):
            self.task.set_goal(state)
