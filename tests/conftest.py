"""Shared test set-up: headless rendering, one torch thread, small helpers."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import pytest


@pytest.fixture(autouse=True)
def _one_thread():
    import torch

    torch.set_num_threads(1)
    yield


def make_episode(index: int, length: int = 6, size: int = 8, action_dim: int = 2, proprio_dim: int = 4,
                 state_dim: int = 5, accepted: bool = True, seed: int = 0):
    """A small synthetic episode with distinct, seed-dependent content."""
    from tcwm_gym.data.format import Episode

    rng = np.random.default_rng(seed + index)
    return Episode(
        index=index,
        seed=seed + index,
        frames=rng.integers(0, 256, (length, size, size, 3), dtype=np.uint8),
        proprio=rng.normal(size=(length, proprio_dim)).astype(np.float32),
        actions=rng.uniform(-1, 1, (length, action_dim)).astype(np.float32),
        states=rng.normal(size=(length, state_dim)),
        rewards=rng.normal(size=length).astype(np.float32),
        probes={"proprio": rng.normal(size=(length, proprio_dim)), "object": rng.normal(size=(length, 3))},
        success=bool(index % 2),
        accepted=accepted,
    )
