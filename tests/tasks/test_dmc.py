"""Tests of the dm-control tasks (reacher-easy, cheetah-run, hopper-hop)."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

from tcwm_gym.tasks import make_task, task_spec
from tcwm_gym.tasks.dmc import ACTION_REPEAT

DIMS = {"reacher": (2, 6, 8), "cheetah": (6, 17, 24), "hopper": (4, 15, 18)}
NAMES = list(DIMS)
SIZE = 48  # small frames keep the file fast; the size itself is tested separately


@pytest.fixture(scope="module", params=NAMES)
def task(request):
    t = make_task(request.param, image_size=SIZE)
    yield t
    t.close()


def _actions(task, n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (n, task.spec.action_dim))


@pytest.mark.parametrize("name", NAMES)
def test_spec(name):
    spec = task_spec(name)
    assert (spec.action_dim, spec.proprio_dim, spec.state_dim) == DIMS[name]
    assert spec.family == "dmc" and spec.default_policy == "expert"
    assert spec.max_steps == 500 and spec.success_threshold == 0.15
    assert spec.render_settings["shadows"] is False
    assert spec.render_settings["action_repeat"] == ACTION_REPEAT == 2
    assert "0.75" in spec.recipe and "SAC" in spec.recipe


def test_image_size_is_per_instance():
    t = make_task("cheetah", image_size=40)
    assert t.spec.image_size == 40 and task_spec("cheetah").image_size == 128
    with pytest.raises(ValueError, match="image_size"):
        make_task("cheetah", image_size=3)


def test_shapes_and_dtypes(task):
    task.reset(seed=0)
    a_dim, p_dim, s_dim = DIMS[task.spec.name]
    res = task.step(np.zeros(a_dim))
    assert isinstance(res.reward, float) and res.terminated is False
    assert 0.0 <= res.reward <= ACTION_REPEAT  # dm-control rewards are in [0, 1] per step
    p = task.proprio()
    assert p.shape == (p_dim,) and p.dtype == np.float32 and np.all(np.isfinite(p))
    s = task.get_state()
    assert s.shape == (s_dim,) and s.dtype == np.float64
    frame = task.render()
    assert frame.shape == (SIZE, SIZE, 3) and frame.dtype == np.uint8
    assert frame.std() > 5  # not a blank frame
    groups = task.probe_groups()
    assert groups["proprio"].shape == (p_dim,)
    extra = "goal" if task.spec.name == "reacher" else "object"
    assert groups[extra].dtype == np.float32 and groups[extra].shape == ((2,) if extra == "goal" else (4,))


def test_proprio_is_sorted_observation_dict(task):
    task.reset(seed=3)
    obs = task._env.task.get_observation(task.physics)
    expected = np.concatenate([np.ravel(obs[k]) for k in sorted(obs)]).astype(np.float32)
    np.testing.assert_array_equal(task.proprio(), expected)


def test_action_bounds(task):
    with pytest.raises(ValueError, match="shape"):
        task.step(np.zeros(task.spec.action_dim + 1))
    task.reset(seed=1)
    s0 = task.get_state()
    task.step(np.full(task.spec.action_dim, 5.0))
    big = task.get_state()
    task.set_state(s0)
    task.step(np.ones(task.spec.action_dim))
    np.testing.assert_allclose(task.get_state(), big, atol=1e-9)  # clipped to 1


def test_deterministic_under_seed(task):
    acts = _actions(task, 15)
    runs = []
    for seed in (7, 7, 8):
        task.reset(seed=seed)
        rewards = [task.step(a).reward for a in acts]
        runs.append((task.get_state(), task.proprio(), rewards))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    assert runs[0][2] == runs[1][2]
    assert not np.allclose(runs[0][0], runs[2][0])


def test_state_round_trip(task):
    task.reset(seed=2)
    for a in _actions(task, 40):
        task.step(a)
    state, proprio, frame = task.get_state(), task.proprio(), task.render()
    for a in _actions(task, 10, seed=1):
        task.step(a)
    assert not np.array_equal(task.render(), frame)
    task.set_state(state)
    np.testing.assert_array_equal(task.render(), frame)
    np.testing.assert_array_equal(task.proprio(), proprio)
    np.testing.assert_array_equal(task.get_state(), state)
    with pytest.raises(ValueError, match="get_state"):
        task.set_state(state[:-1])


def test_sample_goal_and_success(task):
    task.reset(seed=4)
    before = task.get_state()
    goal = task.sample_goal(np.random.default_rng(0))
    np.testing.assert_array_equal(task.get_state(), before)  # current state restored
    np.testing.assert_array_equal(goal, task.sample_goal(np.random.default_rng(0)))
    assert goal.shape == (task.spec.state_dim,)
    assert task.qpos_distance(goal) > 0
    # known failure: a goal pose 0.3 rad away in one limited joint
    far = task.get_state()
    far[task.physics.model.nq - 1] += 0.3
    assert not task.is_success(far)
    # known success: the goal state itself
    task.set_state(goal)
    assert task.is_success(goal) and task.qpos_distance(goal) == 0.0


def test_sample_goal_does_not_change_episode(task):
    acts = _actions(task, 10)
    task.reset(seed=5)
    for a in acts:
        task.step(a)
    ref = task.get_state()
    task.reset(seed=5)
    task.sample_goal(np.random.default_rng(1))
    for a in acts:
        task.step(a)
    np.testing.assert_array_equal(task.get_state(), ref)


def test_unlimited_hinge_is_wrapped():
    t = make_task("reacher", image_size=SIZE)
    t.reset(seed=0)
    goal = t.get_state()
    goal[0] += 2 * np.pi  # shoulder: one full turn is the same pose
    assert t.qpos_distance(goal) < 1e-9 and t.is_success(goal)
    goal[1] += 2 * np.pi  # wrist is limited: not wrapped
    assert not t.is_success(goal)


def test_reacher_own_success_criterion():
    t = make_task("reacher", image_size=SIZE)
    t.reset(seed=0)
    state = t.get_state()
    finger = t.physics.named.data.geom_xpos["finger", :2].copy()
    radii = t.physics.named.model.geom_size[["target", "finger"], 0].sum()
    state[-2:] = finger + [0.5 * radii, 0.0]  # target under the finger
    t.set_state(state)
    assert t.is_success() and t.step(np.zeros(2)).reward > 0
    t.set_state(state)
    np.testing.assert_allclose(t.probe_groups()["goal"], state[-2:], atol=1e-6)
    state[-2:] = finger + [1.5 * radii, 0.0]  # just outside the radius
    t.set_state(state)
    assert not t.is_success()


@pytest.mark.parametrize("name", ["cheetah", "hopper"])
def test_no_intrinsic_success(name):
    t = make_task(name, image_size=SIZE)
    t.reset(seed=0)
    with pytest.raises(ValueError, match="sample_goal"):
        t.is_success(None)


def test_step_before_reset_raises():
    with pytest.raises(RuntimeError, match="reset"):
        make_task("hopper").step(np.zeros(4))


def test_proprio_names_follow_the_observation_dict(task):
    # proprio() concatenates dm-control's observation dict in sorted key order; the names must too.
    task.reset(seed=0)
    obs = task._require_env().task.get_observation(task.physics)
    expected = tuple(f"{k}[{i}]" for k in sorted(obs) for i in range(np.asarray(obs[k]).size))
    assert task.spec.proprio_names == expected and len(expected) == task.spec.proprio_dim
