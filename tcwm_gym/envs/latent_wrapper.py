"""Observation wrappers that replace ``{"pixels", "proprio"}`` with TC-WM latents.

Each observation is encoded by the world model's frozen encoder and projection
(``wm.encode``) without gradients, and reduced to a flat float32 vector:

* ``latent="pooled"``: the mean over patches, ``(d,)``;
* ``latent="flat"``: all patches flattened, ``(N * d,)``;
* ``latent="task"``: the pooled z^s block only (``wm.task_dims``), ``(len(task_dims),)``.

``history=k`` stacks the last ``k`` latents (oldest first) into ``(k * dim,)``; at reset
the history is filled with the first latent. Wrapping the env (rather than giving SB3 a
features extractor) keeps images out of replay buffers and the encoder out of every network.

Example:
    >>> from tcwm_gym.envs import TaskEnv, TCWMObservationWrapper      # doctest: +SKIP
    >>> env = TCWMObservationWrapper(TaskEnv("wall", image_size=64), "wall.safetensors",
    ...                              latent="pooled", history=3)           # doctest: +SKIP
    >>> obs, info = env.reset(seed=0)                                      # doctest: +SKIP
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import VectorEnv, VectorObservationWrapper
from gymnasium.vector.utils import batch_space

from tcwm_gym.envs.model_source import resolve_world_model
from tcwm_gym.world_model.api import TCWMWorldModel

__all__ = ["LATENT_MODES", "latent_feature_dim", "select_latent", "TCWMObservationWrapper",
           "TCWMVectorObservationWrapper"]

LatentMode = Literal["pooled", "flat", "task"]
LATENT_MODES = ("pooled", "flat", "task")


def latent_feature_dim(wm: TCWMWorldModel, latent: str) -> int:
    """Length of one latent observation of ``wm`` in mode ``latent``.

    Raises:
        ValueError: unknown mode, or ``"task"`` on a model without a z^s block.
    """
    if latent == "pooled":
        return wm.latent_dim
    if latent == "flat":
        return wm.num_tokens * wm.latent_dim
    if latent == "task":
        if wm.task_dims.size == 0:
            raise ValueError(
                f"latent='task' needs a model with a z^s block (task_dims), but this {wm.method} "
                "checkpoint has none (trained without the alignment head); use latent='pooled' or 'flat'"
            )
        return int(wm.task_dims.size)
    raise ValueError(f"latent must be one of {LATENT_MODES}, got {latent!r}")


def select_latent(wm: TCWMWorldModel, z: Any, latent: str) -> np.ndarray:
    """Reduce latents ``(B, N, d)`` (torch) to float32 numpy ``(B, dim)`` for mode ``latent``."""
    if latent == "flat":
        out = z.reshape(z.shape[0], -1)
    else:
        out = wm.pooled(z)
        if latent == "task":
            out = out[:, wm.task_dims]
    return np.array(out.detach().cpu().numpy(), dtype=np.float32, copy=True)


def _check_pixel_space(space: gym.Space, wm: TCWMWorldModel, what: str) -> None:
    if not isinstance(space, spaces.Dict) or not {"pixels", "proprio"} <= set(space.spaces):
        raise ValueError(
            f"{what} needs an env whose observations are a Dict with 'pixels' and 'proprio' "
            f"(e.g. TaskEnv), got {space}"
        )
    p = space["proprio"].shape
    if p != (int(wm.header["proprio_dim"]),):
        raise ValueError(
            f"{what}: env proprio has shape {p} but the {wm.task!r} world model expects "
            f"({wm.header['proprio_dim']},); use a checkpoint trained on this task"
        )


class TCWMObservationWrapper(gym.ObservationWrapper):
    """Emit TC-WM latents instead of frames (one encoder call per step).

    Args:
        env: an env with ``{"pixels": uint8 (S, S, 3), "proprio": float32 (P,)}`` observations.
        world_model: a loaded :class:`TCWMWorldModel`, a checkpoint path, or ``None`` for the
            task's default checkpoint (the env must then be a :class:`TaskEnv`).
        latent: ``"pooled"`` | ``"flat"`` | ``"task"`` (see the module docstring).
        history: number of latents stacked into one observation (``>= 1``).
        device: torch device when the model is loaded here.
        encoder_backend: ``"torch"`` or ``"onnxruntime"`` for the frozen encoder (``None``:
            a given model's own, torch for a checkpoint).

    Raises:
        ValueError: bad options, a checkpoint of another task, or a model without z^s for
            ``latent="task"``.
    """

    def __init__(self, env: gym.Env, world_model: TCWMWorldModel | str | Path | None = None,
                 latent: LatentMode = "pooled", history: int = 1, device: str = "cpu",
                 encoder_backend: str | None = None) -> None:
        super().__init__(env)
        if int(history) < 1:
            raise ValueError(f"history must be >= 1, got {history}")
        task = getattr(getattr(env.unwrapped, "task", None), "spec", None)
        self.wm = resolve_world_model(world_model, task.name if task is not None else None, device=device,
                                      encoder_backend=encoder_backend)
        _check_pixel_space(env.observation_space, self.wm, type(self).__name__)
        self.latent = latent
        self.history = int(history)
        self.feature_dim = latent_feature_dim(self.wm, latent)
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.history * self.feature_dim,), dtype=np.float32)
        self._stack: np.ndarray | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        self._stack = None  # the next observation refills the history
        return super().reset(seed=seed, options=options)

    def encode(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """The latent ``(dim,)`` of one raw observation (no history)."""
        z = self.wm.encode(np.asarray(obs["pixels"])[None], np.asarray(obs["proprio"], np.float32)[None])
        return select_latent(self.wm, z, self.latent)[0]

    def observation(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        feat = self.encode(observation)
        if self._stack is None:
            self._stack = np.repeat(feat[None], self.history, axis=0)
        else:
            self._stack = np.concatenate([self._stack[1:], feat[None]], axis=0)
        return self._stack.reshape(-1).copy()


class TCWMVectorObservationWrapper(VectorObservationWrapper):
    """Latent observations for a vector env, with ONE batched encoder call per step.

    The sub-envs (e.g. :class:`TaskEnv` in sync or async workers) emit pixels + proprio;
    this wrapper runs in the main process, so workers never import torch. Use the
    ``forkserver`` or ``spawn`` context for async workers: ``fork`` hangs once torch ran.

    Args:
        env: a vector env with Dict ``{"pixels", "proprio"}`` observations and autoreset
            mode ``NEXT_STEP`` (default) or ``DISABLED``.
        world_model: a loaded model, a checkpoint path, or ``None`` for ``task``'s default.
        latent: ``"pooled"`` | ``"flat"`` | ``"task"``.
        history: latents stacked per sub-env; a sub-env's history is refilled whenever it
            resets (by ``reset()`` or by autoreset).
        task: the sub-envs' task id, checked against the model when given.
        device: torch device when the model is loaded here.
        encoder_backend: ``"torch"`` or ``"onnxruntime"`` (as in :class:`TCWMObservationWrapper`).
    """

    def __init__(self, env: VectorEnv, world_model: TCWMWorldModel | str | Path | None, latent: LatentMode = "pooled",
                 history: int = 1, task: str | None = None, device: str = "cpu",
                 encoder_backend: str | None = None) -> None:
        super().__init__(env)
        if world_model is None and task is None:
            raise ValueError("TCWMVectorObservationWrapper needs world_model= (or task= for its default checkpoint)")
        if int(history) < 1:
            raise ValueError(f"history must be >= 1, got {history}")
        self.wm = resolve_world_model(world_model, task, device=device, encoder_backend=encoder_backend)
        _check_pixel_space(env.single_observation_space, self.wm, type(self).__name__)
        self.latent = latent
        self.history = int(history)
        self.feature_dim = latent_feature_dim(self.wm, latent)
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (self.history * self.feature_dim,),
                                                   dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._stack = np.zeros((self.num_envs, self.history, self.feature_dim), dtype=np.float32)
        self._refill = np.ones(self.num_envs, dtype=bool)
        self._update = np.ones(self.num_envs, dtype=bool)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        mask = None if options is None else options.get("reset_mask")
        self._refill = np.ones(self.num_envs, bool) if mask is None else np.asarray(mask, bool).copy()
        self._update = self._refill.copy()  # a partial reset leaves the other sub-envs' histories alone
        self._autoreset[self._refill] = False
        try:
            return super().reset(seed=seed, options=options)
        finally:
            self._update = np.ones(self.num_envs, bool)

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        # NEXT_STEP autoreset: sub-envs that ended last step return their reset observation now.
        self._refill = self._autoreset.copy()
        obs, rewards, terminations, truncations, infos = super().step(actions)
        if self.metadata.get("autoreset_mode") != gym.vector.AutoresetMode.DISABLED:
            self._autoreset = np.logical_or(terminations, truncations)
        return obs, rewards, terminations, truncations, infos

    def observations(self, observations: dict[str, np.ndarray]) -> np.ndarray:
        z = self.wm.encode(np.asarray(observations["pixels"]), np.asarray(observations["proprio"], np.float32))
        feats = select_latent(self.wm, z, self.latent)  # (num_envs, dim)
        pushed = np.concatenate([self._stack[:, 1:], feats[:, None]], axis=1)
        self._stack = np.where(self._update[:, None, None], pushed, self._stack)
        if self._refill.any():
            self._stack[self._refill] = feats[self._refill][:, None]
        return self._stack.reshape(self.num_envs, -1).copy()
