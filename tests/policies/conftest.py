"""Policy-test helpers: a kinematic stand-in for the robosuite task."""

from __future__ import annotations

import numpy as np
import pytest

from tcwm_gym.policies.robosuite_scripted import CLOSE, OPEN, down_rotation


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


class KinematicStub:
    """A kinematic stand-in (not robosuite) for the phase logic: the grip site moves by
    the commanded delta, and a closed gripper carries the cube with it."""

    def __init__(self, cube=(0.05, -0.02, 0.83), sticky: bool = True):
        self.pos = np.array([-0.1, 0.0, 1.0])
        self.mat = down_rotation(np.pi / 2 + 0.3)
        self.cube = np.array(cube)
        self.cube_mat = _rz(0.2)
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
