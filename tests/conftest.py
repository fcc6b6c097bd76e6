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


def write_dot_dataset(path, episodes: int = 4, length: int = 24, size: int = 16, seed: int = 0):
    """A tiny real dynamical system: a dot on a canvas moved by 2-D velocity actions.

    Frames, proprio (x, y, vx, vy) and actions are consistent with one another, so a world
    model trained on it has something true to learn. Returns the dataset path.
    """
    from tcwm_gym.data import DatasetWriter
    from tcwm_gym.data.format import Episode

    rng = np.random.default_rng(seed)
    meta = {"task": "wall", "policy": "random", "seed": seed, "image_size": size, "max_steps": length,
            "policy_kwargs": {}, "version": "test"}
    w = DatasetWriter(path, meta)
    yy, xx = np.mgrid[0:size, 0:size]
    for k in range(episodes):
        pos = rng.uniform(3, size - 3, 2)
        frames, proprio, actions, states = [], [], [], []
        for _ in range(length):
            a = rng.uniform(-1, 1, 2).astype(np.float32)
            img = np.zeros((size, size, 3), np.uint8)
            img[(xx - pos[0]) ** 2 + (yy - pos[1]) ** 2 <= 4] = (255, 80, 0)
            frames.append(img)
            proprio.append(np.r_[pos, a].astype(np.float32))
            states.append(np.r_[pos, a])
            actions.append(a)
            pos = np.clip(pos + a, 2, size - 3)
        # Episode seeds as a collection's: distinct across dataset seeds (seed 0 keeps 0, 1, ...).
        w.add(Episode(index=k, seed=1000 * seed + k, frames=np.stack(frames), proprio=np.stack(proprio),
                      actions=np.stack(actions), states=np.stack(states),
                      rewards=np.zeros(length, np.float32), probes={"proprio": np.stack(proprio)}))
    return w.finalize()


@pytest.fixture
def dot_dataset(tmp_path):
    """A small dot dataset with its random-encoder token cache: (dataset path, cache path)."""
    from tcwm_gym.data.embed import embed_dataset
    from tcwm_gym.encoders import load_encoder

    path = write_dot_dataset(tmp_path / "dots.h5", episodes=5, length=24, size=16)
    enc = load_encoder("random", dim=24, grid=2, input_size=16, seed=0)
    cache = embed_dataset(path, enc, progress=False)
    return path, cache


TINY_MODEL = dict(num_hist=2, frameskip=2, d_z=16, d_s=4, pred_depth=1, pred_heads=2, pred_mlp_dim=32,
                  proprio_emb_dim=4, action_emb_dim=4)
"""Model options of the tiny test checkpoint."""


def build_wall_checkpoint(root, vis_steps: int = 0):
    """Train a 16-px random-encoder (dim 24, 2x2 grid) TC-WM on the dot dataset (task "wall").

    Returns:
        (checkpoint path, dataset path).
    """
    from pathlib import Path

    import torch

    from tcwm_gym.data.embed import embed_dataset
    from tcwm_gym.encoders import load_encoder
    from tcwm_gym.world_model.train import TrainConfig, train

    torch.set_num_threads(1)
    root = Path(root)
    ds = write_dot_dataset(root / "dots.h5", episodes=5, length=24, size=16)
    cache = embed_dataset(ds, load_encoder("random", dim=24, grid=2, input_size=16, seed=0), progress=False)
    cfg = TrainConfig(dataset=str(ds), cache=str(cache), out=str(root / "run"), steps=4,
                      batch_size=8, val_batches=1, vis_steps=vis_steps)
    train(cfg, TINY_MODEL, progress=False)
    return root / "run" / "best.safetensors", Path(ds)


def build_ldp_with_heldout(root, config):
    """A tiny wall TC-WM (:func:`build_wall_checkpoint`), an LDP trained on its 5 dot episodes with
    ``config``, and 3 dot episodes of another dataset seed with their token cache.

    Returns:
        (checkpoint path, training dataset path, LDP folder, held-out dataset path).
    """
    from pathlib import Path

    from agents.ldp import train_ldp
    from tcwm_gym.data.embed import embed_dataset
    from tcwm_gym.encoders import load_encoder
    from tcwm_gym.world_model import load_world_model

    root = Path(root)
    ckpt, path = build_wall_checkpoint(root / "wm")
    train_ldp(load_world_model(ckpt, load_encoder=False), path, None, config, root / "ldp", progress=False)
    other = write_dot_dataset(root / "other.h5", episodes=3, length=24, size=16, seed=1)
    embed_dataset(other, load_encoder("random", dim=24, grid=2, input_size=16, seed=0), progress=False)
    return ckpt, path, root / "ldp", other


@pytest.fixture(scope="session")
def wall_checkpoint(tmp_path_factory):
    """One tiny trained wall checkpoint (with a visual decoder) shared by the whole session."""
    return build_wall_checkpoint(tmp_path_factory.mktemp("wall_ckpt"), vis_steps=10)


# --- policy tests: a kinematic stand-in for the robosuite task, and one real robosuite episode ---
from tcwm_gym.policies.robosuite_scripted import CLOSE, OPEN, down_rotation  # noqa: E402


def rz(a: float) -> np.ndarray:
    """Rotation by ``a`` radians about the world z axis."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


class KinematicStub:
    """A kinematic stand-in (not robosuite) for the phase logic: the grip site moves by
    the commanded delta, and a closed gripper carries the cube with it."""

    def __init__(self, cube=(0.05, -0.02, 0.83), sticky: bool = True):
        self.pos = np.array([-0.1, 0.0, 1.0])
        self.mat = down_rotation(np.pi / 2 + 0.3)
        self.cube = np.array(cube)
        self.cube_mat = rz(0.2)
        self.grip = OPEN
        self.sticky = sticky  # False: the fingers never hold the cube (a grasp that always misses)

    def eef_pos(self):
        return self.pos.copy()

    def eef_mat(self):
        return self.mat.copy()

    def object_pos(self):
        return self.cube.copy()

    def object_mat(self):
        return self.cube_mat.copy()

    def apply(self, a):
        held = self.sticky and self.grip == CLOSE and np.linalg.norm(self.cube - self.pos) < 0.02
        delta = 0.3 * a[:3] * 0.05
        self.pos = self.pos + delta
        rv = 0.3 * a[3:6] * 0.5
        angle = np.linalg.norm(rv)
        if angle > 1e-12:
            k = rv / angle
            kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
            rot = np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx
            self.mat = rot @ self.mat
        if held:
            self.cube = self.cube + delta
        self.grip = CLOSE if a[6] > 0 else OPEN


@pytest.fixture
def kinematic_stub():
    """The :class:`KinematicStub` class (call it to build one)."""
    return KinematicStub


@pytest.fixture
def robosuite_episode():
    """Run one seeded episode of a policy in the real robosuite task; return (terminated, success)."""

    def run(name: str, policy) -> tuple[bool, bool]:
        from tcwm_gym.tasks import make_task

        task = make_task(name, image_size=32)
        try:
            task.reset(seed=0)
            policy.reset(task, np.random.default_rng(0))
            for _ in range(task.spec.max_steps):
                res = task.step(policy.act(task))
                if res.terminated:
                    break
            return bool(res.terminated), bool(task.is_success())
        finally:
            task.close()

    return run
