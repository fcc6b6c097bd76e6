"""Tests of the robosuite tasks (Lift, Can, Square): dimensions, frames, seeding, state."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

from tcwm_gym.tasks import make_task, task_spec
from tcwm_gym.tasks.robosuite_tasks import PROPRIO_KEYS

NAMES = ["lift", "can", "square"]
STATE_DIMS = {"lift": 34, "can": 73, "square": 47}
SIZE = 64  # small frames keep the file fast; the default size is checked on the spec


@pytest.fixture(scope="module", params=NAMES)
def task(request):
    # One simulator per task for the whole module: robosuite's model compile takes seconds.
    t = make_task(request.param, image_size=SIZE)
    yield t
    t.close()


def _actions(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (n, 7))


@pytest.mark.parametrize("name", NAMES)
def test_spec(name):
    spec = task_spec(name)
    assert (spec.action_dim, spec.proprio_dim, spec.state_dim) == (7, 43, STATE_DIMS[name])
    assert spec.family == "manipulation" and spec.default_policy == "scripted"
    assert spec.camera == "agentview" and spec.image_size == 128
    assert spec.render_settings["shadows"] is False and spec.render_settings["reflections"] is False
    assert spec.intrinsic_success and "successful episodes only" in spec.recipe


def test_constructor_is_cheap_and_validates():
    t = make_task("lift", image_size=32)
    assert t._env is None and t.spec.image_size == 32 and task_spec("lift").image_size == 128
    with pytest.raises(ValueError, match="image_size"):
        make_task("lift", image_size=4)


def test_shapes_dtypes_and_action_check(task):
    task.reset(seed=0)
    assert task.env.action_spec[0].shape == (7,)
    res = task.step(np.zeros(7))
    assert isinstance(res.reward, float) and "success" in res.info
    p = task.proprio()
    assert p.shape == (43,) and p.dtype == np.float32 and np.all(np.isfinite(p))
    s = task.get_state()
    assert s.shape == (STATE_DIMS[task.spec.name],) and s.dtype == np.float64
    groups = task.probe_groups()
    goal_dim = 3 if task.spec.name == "lift" else 7
    assert groups["object"].shape == (7,) and groups["goal"].shape == (goal_dim,)
    assert all(v.dtype == np.float32 for v in groups.values())
    with pytest.raises(ValueError, match="shape"):
        task.step(np.zeros(6))


def test_proprio_matches_robosuite_observations(task):
    """Our 43-D vector equals robosuite's own observables (incl. eef_quat_site)."""
    task.reset(seed=1)
    for a in _actions(3, seed=1):
        task.step(a)
    obs = task.env._get_observations(force_update=True)
    expected = np.concatenate([obs[k] for k, _ in PROPRIO_KEYS]).astype(np.float32)
    np.testing.assert_allclose(task.proprio(), expected, rtol=1e-6, atol=1e-6)
    # The site quaternion is a unit quaternion and differs from the legacy body one.
    q_site = task.proprio()[35:39]
    assert abs(np.linalg.norm(q_site) - 1) < 1e-5


def test_render_upright(task):
    """An object placed near the camera shows up in the lower half of the frame, where
    robosuite's own camera projection puts it (an upside-down frame puts it in the top)."""
    from robosuite.utils.camera_utils import (
        get_camera_transform_matrix,
        project_points_from_world_to_camera,
    )

    task.reset(seed=0)
    env = task.env
    near = {"lift": [0.2, 0.0, 0.83], "can": [0.25, -0.25, 0.86], "square": [0.15, -0.2, 0.83]}
    pos = np.array(near[task.spec.name])
    task.set_object_pose(pos)
    frame = task.render()
    assert frame.shape == (SIZE, SIZE, 3) and frame.dtype == np.uint8
    with_obj = frame.astype(np.int16)
    task.set_object_pose(pos + [0, 0, -5.0])  # below the floor: out of view
    without = task.render().astype(np.int16)
    changed = np.abs(with_obj - without).sum(-1) > 30
    assert changed.sum() > 3, "moving the object did not change the frame"
    rows = np.nonzero(changed)[0]
    k = get_camera_transform_matrix(env.sim, task.spec.camera, SIZE, SIZE)
    row, _col = project_points_from_world_to_camera(pos[None], k, SIZE, SIZE)[0]
    assert rows.mean() > SIZE / 2
    assert abs(rows.mean() - row) < SIZE / 8


def test_determinism_under_seed(task):
    def rollout(seed):
        task.reset(seed=seed)
        first = task.get_state()
        for a in _actions(5):
            task.step(a)
        return first, task.get_state(), task.render()

    s0, e0, f0 = rollout(3)
    s1, e1, f1 = rollout(3)
    np.testing.assert_array_equal(s0, s1)
    np.testing.assert_array_equal(e0, e1)
    np.testing.assert_array_equal(f0, f1)
    s2, _, _ = rollout(4)
    assert not np.allclose(s0, s2), "a different seed gave the same initial state"


def test_state_round_trip(task):
    task.reset(seed=5)
    acts = _actions(6, seed=5)
    acts[:, 6] = 1.0  # close the gripper: exercises the restored finger command
    for a in acts[:3]:
        task.step(a)
    state, proprio, frame = task.get_state(), task.proprio(), task.render()
    for a in acts[3:]:
        task.step(a)
    after = task.get_state()
    task.set_state(state)
    np.testing.assert_array_equal(task.get_state(), state)
    np.testing.assert_array_equal(task.proprio(), proprio)
    np.testing.assert_array_equal(task.render(), frame)
    for a in acts[3:]:
        task.step(a)
    # MuJoCo's solver warm start is not part of the state: equal up to solver tolerance.
    np.testing.assert_allclose(task.get_state(), after, atol=1e-4)
    with pytest.raises(ValueError, match="get_state"):
        task.set_state(np.zeros(3))


def test_success_false_after_reset_true_on_constructed_state(task):
    task.reset(seed=0)
    assert task.is_success() is False
    name = task.spec.name
    if name == "lift":
        placed = [0.0, 0.0, task.env.model.mujoco_arena.table_offset[2] + 0.15]  # held high
    elif name == "can":
        placed = [*(task.target_pos()[:2] - [0.04, 0.05]), 0.86]  # inside its bin section
    else:
        placed = [*task.target_pos()[:2], task.env.table_offset[2] + 0.01]  # around the peg
    task.set_object_pose(np.array(placed))
    assert task.is_success() is True
    task.reset(seed=0)
    assert task.is_success() is False


def test_sample_goal_is_a_success_state_and_restores(task):
    if task.spec.name != "lift":
        pytest.skip("Can/Square goal sampling runs ~130 scripted steps; kept out of the fast file")
    task.reset(seed=2)
    start = task.get_state()
    goal = task.sample_goal(np.random.default_rng(0))
    np.testing.assert_array_equal(task.get_state(), start)
    assert goal.shape == start.shape and not task.is_success()
    task.set_state(goal)
    assert task.is_success()
