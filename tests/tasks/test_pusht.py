"""Tests of the Push-T task on the real gym-pusht (pymunk) simulator."""

from __future__ import annotations

import numpy as np
import pytest

from tcwm_gym.tasks import make_task, task_spec
from tcwm_gym.tasks.pusht import GOAL_STEPS, PushTTask

SIZE = 64
GOAL_ZONE = np.array([256.0, 256.0, np.pi / 4])


def _state(agent=(100.0, 100.0), block=(256.0, 256.0, 0.0)) -> np.ndarray:
    return np.array([*agent, *block, 0.0, 0.0, 0.0, 0.0, 0.0])


def _run(task: PushTTask, seed: int, actions: np.ndarray) -> tuple[list, np.ndarray]:
    task.reset(seed=seed)
    frames, states = [task.render()], [task.get_state()]
    for a in actions:
        task.step(a)
        frames.append(task.render())
        states.append(task.get_state())
    return frames, np.array(states)


def _towards_block(task: PushTTask) -> np.ndarray:
    """A normalised action aiming at the block's centre (to create contacts)."""
    return task.block_center() / 256.0 - 1.0


def test_spec_and_cheap_constructor():
    spec = task_spec("pusht")
    assert (spec.action_dim, spec.proprio_dim, spec.state_dim) == (2, 5, 10)
    assert spec.family == "pushing" and spec.default_policy == "mixed" and spec.max_steps == 200
    assert spec.success_threshold == 20.0 and "PushT-v0" in spec.source and spec.intrinsic_success
    t = make_task("pusht", image_size=40)
    assert t.spec.image_size == 40 and task_spec("pusht").image_size == 128 and t._env is None
    with pytest.raises(RuntimeError, match="reset"):
        t.proprio()


@pytest.mark.parametrize("size", [32, 128])
def test_shapes_and_dtypes(size):
    t = PushTTask(image_size=size)  # 32 < 96: env.render() would crash there
    t.reset(seed=0)
    res = t.step(np.array([0.2, -0.4]))
    assert isinstance(res.reward, float) and isinstance(res.terminated, bool)
    assert 0.0 <= res.info["coverage"] <= 1.0
    frame = t.render()
    assert frame.shape == (size, size, 3) and frame.dtype == np.uint8 and frame.flags.writeable
    p = t.proprio()
    assert p.shape == (5,) and p.dtype == np.float32 and p[4] in (0.0, 1.0)
    s = t.get_state()
    assert s.shape == (10,) and s.dtype == np.float64 and 0.0 <= s[4] < 2 * np.pi
    np.testing.assert_allclose(p[:4], s[[0, 1, 5, 6]], rtol=1e-5)
    groups = t.probe_groups()
    shapes = {k: v.shape for k, v in groups.items()}
    assert shapes == {"proprio": (5,), "object": (4,), "goal": (4,)}
    assert all(v.dtype == np.float32 for v in groups.values())


def test_action_shape_is_checked_and_range_clipped():
    a, b = PushTTask(image_size=SIZE), PushTTask(image_size=SIZE)
    a.reset(seed=3)
    b.reset(seed=3)
    with pytest.raises(ValueError, match="shape"):
        a.step(np.zeros(4))
    a.step(np.array([3.0, -7.0]))
    b.step(np.array([1.0, -1.0]))
    np.testing.assert_array_equal(a.get_state(), b.get_state())
    for _ in range(10):
        b.step(np.array([1.0, -1.0]))
    x, y = b.agent_position()
    assert x > 400 and y < 100  # (1, -1) is the target (512, 0): the top-right corner


def test_deterministic_under_seed():
    actions = np.random.default_rng(0).uniform(-1, 1, (20, 2))
    f1, s1 = _run(PushTTask(image_size=SIZE), 5, actions)
    f2, s2 = _run(PushTTask(image_size=SIZE), 5, actions)
    np.testing.assert_array_equal(s1, s2)
    assert all(np.array_equal(x, y) for x, y in zip(f1, f2))
    _, s3 = _run(PushTTask(image_size=SIZE), 6, actions)
    assert not np.allclose(s1[0], s3[0])


def test_state_round_trip_and_render():
    a, b, c = (PushTTask(image_size=SIZE) for _ in range(3))
    a.reset(seed=0)
    b.reset(seed=1)
    for _ in range(8):
        a.step(_towards_block(a))
    state = a.get_state()
    b.set_state(state)
    c.set_state(state)  # works before any reset, too
    np.testing.assert_array_equal(b.get_state(), state)
    np.testing.assert_array_equal(a.proprio(), b.proprio())
    assert np.array_equal(b.render(), c.render())
    # A restored block's transform can differ from the simulated one in the last bit
    # (pymunk recomputes its centre of gravity), which may flip a stray edge pixel.
    differ = np.any(a.render() != b.render(), axis=-1)
    assert differ.mean() < 0.002
    with pytest.raises(ValueError, match="shape"):
        a.set_state(np.zeros(6))


def test_set_state_places_the_block_exactly():
    # gym-pusht's reset_to_state sets the angle after the position and misplaces the block.
    t = PushTTask(image_size=SIZE)
    t.reset(seed=0)
    t.set_state(np.array([100.0, 100.0, 200.0, 300.0, 1.0]))  # DINO-WM's 5-D layout
    np.testing.assert_allclose(t.block_pose(), [200.0, 300.0, 1.0], atol=1e-9)
    np.testing.assert_allclose(t.get_state()[5:], 0.0)
    t.set_state(np.array([100.0, 100.0, 200.0, 300.0, 1.0, 3.0, -2.0]))  # 7-D, with agent velocity
    np.testing.assert_allclose(t.get_state()[5:7], [3.0, -2.0])


def test_frame_is_in_env_pixel_coordinates():
    t = PushTTask(image_size=128)
    t.reset(seed=0)
    t.set_state(_state(agent=(100.0, 400.0), block=(400.0, 100.0, 0.0)))
    frame = t.render().astype(int)
    r, g, b = frame[400 // 4, 100 // 4]  # the agent (RoyalBlue) at x=100, y=400 (y down)
    assert b > 180 and r < 120
    assert np.abs(frame[100 // 4, 100 // 4] - 255).max() < 10  # empty floor at the mirror point


def test_contact_bit():
    t = PushTTask(image_size=SIZE)
    t.reset(seed=0)
    t.set_state(_state(agent=(256.0, 256.0 - 15.0)))  # touching the top of the T's bar
    assert t.proprio()[4] == 1.0
    t.set_state(_state(agent=(256.0, 200.0)))
    assert t.proprio()[4] == 0.0


def test_success_with_a_goal_state():
    t = PushTTask(image_size=SIZE)
    t.reset(seed=0)
    goal = _state(block=(250.0, 260.0, 0.05))
    t.set_state(goal)
    assert t.is_success(goal)
    # 0.15 rad away across the 0 / 2 pi wrap, agent 10 px away
    t.set_state(_state(agent=(110.0, 100.0), block=(250.0, 260.0, 2 * np.pi - 0.1)))
    assert t.is_success(goal)
    t.set_state(_state(block=(280.0, 260.0, 0.05)))  # block 30 px off
    assert not t.is_success(goal)
    t.set_state(_state(block=(250.0, 260.0, 0.05 + 0.5)))  # 0.5 rad > pi / 9
    assert not t.is_success(goal)
    with pytest.raises(ValueError, match="goal"):
        t.is_success(np.zeros(3))


def test_success_without_goal_is_coverage():
    t = PushTTask(image_size=SIZE)
    t.reset(seed=0)
    t.set_state(_state(block=tuple(GOAL_ZONE)))
    assert t.coverage() > 0.99 and t.is_success()
    t.set_state(_state(block=(256.0, 256.0, np.pi / 4 + 0.6)))
    assert t.coverage() < 0.95 and not t.is_success()


def test_sample_goal_leaves_the_simulation_untouched():
    a, b = PushTTask(image_size=SIZE), PushTTask(image_size=SIZE)
    for t in (a, b):
        t.reset(seed=2)
        for _ in range(10):  # into contact, so that solver caches matter
            t.step(_towards_block(t))
    goal = a.sample_goal(np.random.default_rng(0))
    np.testing.assert_array_equal(a.get_state(), b.get_state())
    for _ in range(10):
        act = _towards_block(a)
        a.step(act)
        b.step(act)
    np.testing.assert_array_equal(a.get_state(), b.get_state())
    assert goal.shape == (10,)


def test_sample_goal_is_reachable_and_seeded():
    t = PushTTask(image_size=SIZE)
    t.reset(seed=0)
    here = t.get_state()
    g1 = t.sample_goal(np.random.default_rng(4))
    np.testing.assert_array_equal(g1, t.sample_goal(np.random.default_rng(4)))
    assert np.linalg.norm(g1[:2] - here[:2]) > 20.0  # the pusher moved during GOAL_STEPS steps
    assert np.all((g1[:4] > 0) & (g1[:4] < 512))
    # Replaying the same rollout by hand lands on the same goal.
    from tcwm_gym.policies.pusht_scripted import PushTScriptedPolicy

    policy = PushTScriptedPolicy(task="pusht")
    policy.reset(t, np.random.default_rng(4))
    t.set_state(here)
    for _ in range(GOAL_STEPS):
        t.step(policy.act(t))
    np.testing.assert_allclose(t.get_state(), g1, atol=1e-6)
    t.set_state(g1)
    assert t.is_success(g1)


def test_active_goal_changes_probe_and_target():
    t = PushTTask(image_size=SIZE)
    t.reset(seed=0)
    gx, gy, gth = GOAL_ZONE
    expected = [gx, gy, np.sin(gth), np.cos(gth)]
    np.testing.assert_allclose(t.probe_groups()["goal"], expected, rtol=1e-6)
    goal = _state(block=(300.0, 200.0, 1.0))
    t.set_goal(goal)
    np.testing.assert_allclose(t.target_block_pose(), [300.0, 200.0, 1.0])
    expected = [300.0, 200.0, np.sin(1.0), np.cos(1.0)]
    np.testing.assert_allclose(t.probe_groups()["goal"], expected, rtol=1e-6)
    x, y, th = t.block_pose()
    expected = [x, y, np.sin(th), np.cos(th)]
    np.testing.assert_allclose(t.probe_groups()["object"], expected, rtol=1e-6)
    t.set_goal(None)
    np.testing.assert_allclose(t.target_block_pose(), GOAL_ZONE)


def test_angle_diff_is_the_shorter_way_round():
    from tcwm_gym.tasks.pusht import angle_diff

    assert angle_diff(0.1, 2 * np.pi - 0.1) == pytest.approx(0.2)
    assert angle_diff(7 * np.pi, 0.0) == pytest.approx(np.pi)
    assert angle_diff(-0.3, 0.2) == pytest.approx(0.5) and angle_diff(1.0, 1.0) == 0.0


def test_simulate_is_step_without_the_bookkeeping():
    """The oracle's rollouts call ``simulate``: it must leave exactly ``step``'s state, contacts included."""
    task = PushTTask(image_size=SIZE)
    task.reset(seed=3)
    start = _state(agent=(200.0, 256.0), block=(256.0, 256.0, 0.3))
    rng = np.random.default_rng(0)
    pushes = [_towards_block] * 6 + [lambda t: rng.uniform(-1, 1, 2)] * 6
    states = {}
    for how in ("step", "simulate"):
        task.set_state(start)
        rng = np.random.default_rng(0)
        traj = []
        for push in pushes:
            getattr(task, how)(push(task))
            traj.append(task.get_state())
        states[how] = np.array(traj)
    np.testing.assert_array_equal(states["simulate"], states["step"])
    assert np.abs(states["step"][-1, 2:5] - start[2:5]).max() > 1.0  # the pusher did move the block
    with pytest.raises(ValueError, match="action must have shape"):
        task.simulate(np.zeros(3))
