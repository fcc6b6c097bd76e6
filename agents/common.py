"""Small helpers shared by the planners: latent shapes and frameskip action chunks."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import Tensor

__all__ = ["split_frameskip", "as_history", "as_single", "RandomAgent"]


def split_frameskip(actions: Any, frameskip: int) -> np.ndarray:
    """Model-step actions ``(K, fs * A)`` -> the env actions to execute, ``(K * fs, A)`` float32.

    One model step concatenates ``frameskip`` consecutive env actions (DINO-WM's convention,
    :func:`tcwm_gym.world_model.windows.group_actions`); this undoes that grouping.
    """
    a = np.asarray(actions.detach().cpu() if isinstance(actions, Tensor) else actions, dtype=np.float32)
    if a.ndim != 2 or a.shape[1] % frameskip:
        raise ValueError(f"actions must be (K, frameskip*A) with frameskip={frameskip}, got {a.shape}")
    return a.reshape(a.shape[0] * frameskip, a.shape[1] // frameskip)


def as_history(z: Any, device: torch.device | str = "cpu") -> Tensor:
    """One observation's latent history as ``(1, H0, N, d)``.

    Accepts ``(N, d)`` (one frame), ``(H0, N, d)`` or ``(1, H0, N, d)``.
    """
    z = torch.as_tensor(z, dtype=torch.float32, device=device)
    if z.dim() == 2:
        z = z[None, None]
    elif z.dim() == 3:
        z = z[None]
    if z.dim() != 4 or z.shape[0] != 1:
        raise ValueError(f"latent history must be (N, d), (H0, N, d) or (1, H0, N, d); got {tuple(z.shape)}")
    return z


def as_single(z: Any, device: torch.device | str = "cpu") -> Tensor:
    """One frame's per-patch latent as ``(N, d)``; accepts ``(N, d)`` or ``(1, N, d)``."""
    z = torch.as_tensor(z, dtype=torch.float32, device=device)
    if z.dim() == 3 and z.shape[0] == 1:
        z = z[0]
    if z.dim() != 2:
        raise ValueError(f"a single latent must be (N, d) or (1, N, d); got {tuple(z.shape)}")
    return z


_STREAM = 0x52414E44  # "RAND": this agent's own seed stream


class RandomAgent:
    """Uniform random actions with the planners' interface: the baseline of the plan protocol.

    ``env_actions`` returns ``execute * frameskip`` env actions per call, the same number CEM
    executes per plan, so both run under the same replanning budget.
    """

    def __init__(self, action_space: Any, frameskip: int, execute: int = 5, seed: int = 0) -> None:
        self.low = np.asarray(action_space.low, dtype=np.float32)
        self.high = np.asarray(action_space.high, dtype=np.float32)
        self.n = int(execute) * int(frameskip)
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        # Never the bare seed: the env seeds its own np_random (which draws the goal) from the
        # same integer, and a generator built from it would replay the goal's random rollout.
        self.rng = np.random.default_rng(None if seed is None else [int(seed), _STREAM])

    def env_actions(self, z_now: Any = None, z_goal: Any = None) -> np.ndarray:
        """``(execute * frameskip, action_dim)`` float32 actions; the latents are ignored."""
        return self.rng.uniform(self.low, self.high, size=(self.n, self.low.size)).astype(np.float32)
