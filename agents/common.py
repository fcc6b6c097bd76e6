"""Small helpers shared by the planners: latent shapes, frameskip action chunks, seed streams,
the random-action baseline and the Wilson interval of a success rate."""

from __future__ import annotations

from typing import Any

import math

import numpy as np
import torch
from torch import Tensor

__all__ = ["split_frameskip", "as_history", "as_single", "stream_seed", "RandomAgent", "wilson_interval"]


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


def stream_seed(*keys: int) -> int:
    """One 63-bit seed mixed from several integers (episode seed, run seed, stream tag).

    Runs that differ in any key get independent streams, and no stream equals the one the
    env draws from the bare episode seed (the goal sampler's).
    """
    state = np.random.SeedSequence([int(k) & (2**63 - 1) for k in keys]).generate_state(2, np.uint32)
    return (int(state[0]) << 31) | (int(state[1]) >> 1)


_STREAM = 0x52414E44  # "RAND": this agent's own seed stream


class RandomAgent:
    """Uniform random actions with the planners' interface: the baseline of the plan protocol.

    ``env_actions`` returns ``execute * frameskip`` env actions per call, the same number CEM
    executes per plan, so both run under the same replanning budget.

    Args:
        action_space: the env's ``Box`` action space.
        frameskip: env steps per model step.
        execute: model steps per "plan".
        seed: episode seed of the first :meth:`reset`.
        run_seed: seed of this run (the model seed of a benchmark row): two runs on the same
            episodes but different run seeds draw different actions.
    """

    def __init__(self, action_space: Any, frameskip: int, execute: int = 5, seed: int = 0, run_seed: int = 0) -> None:
        self.low = np.asarray(action_space.low, dtype=np.float32)
        self.high = np.asarray(action_space.high, dtype=np.float32)
        self.n = int(execute) * int(frameskip)
        self.run_seed = int(run_seed)
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        # Never the bare seed: the env seeds its own np_random (which draws the goal) from the
        # same integer, and a generator built from it would replay the goal's random rollout.
        self.rng = np.random.default_rng(None if seed is None else stream_seed(seed, self.run_seed, _STREAM))

    def env_actions(self, z_now: Any = None, z_goal: Any = None, **_: Any) -> np.ndarray:
        """``(execute * frameskip, action_dim)`` float32 actions; the latents are ignored."""
        return self.rng.uniform(self.low, self.high, size=(self.n, self.low.size)).astype(np.float32)


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a success rate (95 % for ``z = 1.96``); ``(0, 1)`` when ``n = 0``.

    Unlike the normal approximation it stays inside ``[0, 1]`` and is not degenerate at
    0 or ``n`` successes, which small planning evaluations often hit.
    """
    if n <= 0:
        return 0.0, 1.0
    if not 0 <= successes <= n:
        raise ValueError(f"successes={successes} must lie in 0..n={n}")
    p, z2 = successes / n, z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    # At 0 or n successes the bound is exactly 0 or 1; the float sum can land one ulp inside it.
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == n else min(1.0, centre + half)
    return low, high
