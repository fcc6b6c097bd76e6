"""Observation wrappers for the baselines a latent agent is compared with.

All three sit on a :class:`~tcwm_gym.envs.task_env.TaskEnv` (Dict ``pixels`` + ``proprio``):

* :class:`StateObservation` — the true proprio/state vector (SAC on state);
* :class:`PixelObservation` — the raw frame, optionally downsized (SB3 ``CnnPolicy``);
* :class:`FrozenEmbeddingObservation` — the frozen encoder's patch tokens pooled over
  patches, with no world model (SAC on raw foundation embeddings).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["StateObservation", "PixelObservation", "FrozenEmbeddingObservation"]


class StateObservation(gym.ObservationWrapper):
    """Observation = the proprio vector (float32)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.observation_space = env.observation_space["proprio"]

    def observation(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        return np.asarray(observation["proprio"], dtype=np.float32).copy()


class PixelObservation(gym.ObservationWrapper):
    """Observation = the RGB frame, ``uint8 (S, S, 3)``, area-resized to ``size`` if given."""

    def __init__(self, env: gym.Env, size: int | None = None) -> None:
        super().__init__(env)
        s = size or env.observation_space["pixels"].shape[0]
        self.size = int(s)
        self.observation_space = spaces.Box(0, 255, (self.size, self.size, 3), dtype=np.uint8)

    def observation(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        img = np.asarray(observation["pixels"])
        if img.shape[0] != self.size:
            import cv2

            img = cv2.resize(img, (self.size, self.size), interpolation=cv2.INTER_AREA)
        return np.ascontiguousarray(img, dtype=np.uint8).copy()


class FrozenEmbeddingObservation(gym.ObservationWrapper):
    """Observation = mean-pooled frozen-encoder tokens ``(D,)`` (float32), plus proprio if asked.

    Args:
        env: a TaskEnv.
        encoder: a loaded :class:`~tcwm_gym.encoders.FrozenEncoder`.
        with_proprio: append the proprio vector (the TC-WM latent also sees proprio).
    """

    def __init__(self, env: gym.Env, encoder: Any, with_proprio: bool = False) -> None:
        super().__init__(env)
        self.encoder = encoder
        self.with_proprio = with_proprio
        dim = encoder.info.dim + (env.observation_space["proprio"].shape[0] if with_proprio else 0)
        self.observation_space = spaces.Box(-np.inf, np.inf, (dim,), dtype=np.float32)

    def observation(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        tok = self.encoder.encode(np.asarray(observation["pixels"])[None])[0]
        feat = tok.mean(dim=0).cpu().numpy().astype(np.float32)
        if self.with_proprio:
            feat = np.concatenate([feat, np.asarray(observation["proprio"], np.float32)])
        return feat
