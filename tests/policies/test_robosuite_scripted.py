"""Tests of the scripted robosuite demonstrators: controller maths, phase logic, a real episode."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

from conftest import rz
from tcwm_gym.policies import make_policy
from tcwm_gym.policies.robosuite_scripted import (
    CLOSE,
    OPEN,
    LiftScriptedPolicy,
    down_rotation,
    nearest_symmetric_yaw,
    pose_action,
    wrap_angle,
)


def test_angle_helpers():
    assert wrap_angle(3 * np.pi / 2) == pytest.approx(-np.pi / 2)
    assert wrap_angle(0.3) == pytest.approx(0.3)
    # a cube face every 90 degrees: the one nearest the fingers is chosen
    assert nearest_symmetric_yaw(1.5, 0.1, np.pi / 2) == pytest.approx(0.1 + np.pi / 2)
    assert nearest_symmetric_yaw(-0.2, 0.1, np.pi / 2) == pytest.approx(0.1)


def test_down_rotation_is_a_downward_frame():
    for yaw in (0.0, 0.7, -2.0):
        r = down_rotation(yaw)
        np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
        assert np.linalg.det(r) == pytest.approx(1.0)
        np.testing.assert_allclose(r[:, 2], [0, 0, -1])  # pointing down
        assert np.arctan2(r[1, 0], r[0, 0]) == pytest.approx(yaw)  # finger axis heading


def test_pose_action_direction_and_saturation():
    r = down_rotation(0.0)
    pos = np.array([0.0, 0.0, 1.0])
    a = pose_action(pos, r, pos, r, OPEN)
    np.testing.assert_allclose(a, [0, 0, 0, 0, 0, 0, -1], atol=1e-12)
    a = pose_action(pos, r, pos + [0.01, -0.5, 0.0], r, CLOSE)
    assert 0 < a[0] < 1 and a[1] == -1.0 and a[6] == 1.0  # proportional, then clipped
    # a target turned +0.2 rad about world z asks for a positive z rotation only
    a = pose_action(pos, r, pos, rz(0.2) @ r, OPEN)
    assert a[5] > 0 and np.allclose(a[3:5], 0, atol=1e-9)


def test_lift_phase_sequence_on_kinematic_stub(kinematic_stub):
    stub = kinematic_stub()
    policy = LiftScriptedPolicy(task="lift", noise=0.0)
    policy.reset(stub, np.random.default_rng(0))
    seen = [policy.phase]
    for _ in range(150):
        a = policy.act(stub)
        assert a.shape == (7,) and a.dtype == np.float32 and np.all(np.abs(a) <= 1)
        stub.apply(a)
        if policy.phase != seen[-1]:
            seen.append(policy.phase)
    assert seen == ["approach", "descend", "grasp", "lift"]
    assert stub.cube[2] > 0.83 + 0.1  # the stub's cube was carried up
    # the fingers were turned onto a cube face (90-degree symmetry), pointing down
    finger_yaw = np.arctan2(stub.mat[1, 0], stub.mat[0, 0])
    assert abs(wrap_angle(4 * (finger_yaw - 0.2))) < 0.05 * 4
    assert policy.accept(0.0, True) and not policy.accept(10.0, False)


def test_noise_is_seeded_and_validated(kinematic_stub):
    with pytest.raises(ValueError, match="noise"):
        LiftScriptedPolicy(task="lift", noise=-1)
    acts = []
    for _ in range(2):
        stub = kinematic_stub()
        p = make_policy("lift", "scripted", noise=0.1)
        p.reset(stub, np.random.default_rng(7))
        acts.append(p.act(stub))
    np.testing.assert_array_equal(acts[0], acts[1])


@pytest.mark.slow
@pytest.mark.parametrize("name", ["lift", "can", "square"])
def test_scripted_episode_succeeds(name, robosuite_episode):
    """One seeded demonstration per task reaches robosuite's own success test."""
    policy = make_policy(name, "scripted", noise=0.05)
    terminated, success = robosuite_episode(name, policy)
    assert terminated and success
    assert policy.accept(0.0, success)
