"""Tests of the numpy Wall task (two rooms, a fixed door, collisions)."""

from __future__ import annotations

import numpy as np
import pytest

from tcwm_gym.tasks import make_task, task_spec
from tcwm_gym.tasks.wall import (BORDER, CANVAS, DINOWM_MARGIN, DOOR_Y, DOT_RADIUS, MAX_SPEED, WALL_HALF_WIDTH, WALL_X,
                                 WallTask)

LEFT_FACE = WALL_X - WALL_HALF_WIDTH - DOT_RADIUS  # where the dot's centre stops, left of the wall
DOOR_CENTRE = (DOOR_Y[0] + DOOR_Y[1]) / 2


def _run(task: WallTask, seed: int, actions: np.ndarray) -> tuple[list, list]:
    task.reset(seed=seed)
    frames, states = [task.render()], [task.get_state()]
    for a in actions:
        task.step(a)
        frames.append(task.render())
        states.append(task.get_state())
    return frames, states


def test_spec_and_registry():
    spec = task_spec("wall")
    assert (spec.action_dim, spec.proprio_dim, spec.state_dim) == (2, 4, 4)
    assert spec.family == "navigation" and spec.max_steps == 50 and spec.default_policy == "random"
    assert spec.success_threshold == 4.5 and spec.image_size == 128 and spec.recipe
    assert spec.intrinsic_success is False  # success needs a goal
    t = make_task("wall", image_size=40)
    assert isinstance(t, WallTask) and t.spec.image_size == 40
    assert task_spec("wall").image_size == 128
    with pytest.raises(ValueError, match="image_size"):
        WallTask(image_size=4)


@pytest.mark.parametrize("size", [64, 128])
def test_shapes_and_dtypes(size):
    t = WallTask(image_size=size)
    t.reset(seed=0)
    res = t.step(np.array([0.5, -0.5]))
    assert isinstance(res.reward, float) and res.terminated is False
    frame = t.render()
    assert frame.shape == (size, size, 3) and frame.dtype == np.uint8
    p = t.proprio()
    assert p.shape == (4,) and p.dtype == np.float32
    s = t.get_state()
    assert s.shape == (4,) and s.dtype == np.float64
    np.testing.assert_allclose(p, s, rtol=1e-6)
    assert set(t.probe_groups()) == {"proprio", "goal"}
    assert all(v.dtype == np.float32 for v in t.probe_groups().values())


def test_action_shape_is_checked_and_range_clipped():
    t = WallTask(image_size=32)
    t.reset(seed=0)
    for bad in (np.zeros(3), np.zeros((2, 2)), np.array([np.nan, 0.0])):
        with pytest.raises(ValueError):
            t.step(bad)
    start = np.array([10.0, 10.0, 0.0, 0.0])
    t.set_state(start)
    t.step(np.array([5.0, -0.25]))
    clipped = t.get_state()
    t.set_state(start)
    t.step(np.array([1.0, -0.25]))
    np.testing.assert_array_equal(clipped, t.get_state())
    np.testing.assert_allclose(clipped[2:], [MAX_SPEED, -0.25 * MAX_SPEED])


def test_deterministic_under_seed():
    actions = np.random.default_rng(3).uniform(-1, 1, (30, 2))
    f1, s1 = _run(WallTask(image_size=48), 11, actions)
    f2, s2 = _run(WallTask(image_size=48), 11, actions)
    assert all(np.array_equal(a, b) for a, b in zip(f1, f2))
    np.testing.assert_array_equal(np.array(s1), np.array(s2))
    _, s3 = _run(WallTask(image_size=48), 12, actions)
    assert not np.allclose(s1[0], s3[0])


def test_state_round_trip_and_render():
    a, b = WallTask(image_size=64), WallTask(image_size=64)
    a.reset(seed=0)
    b.reset(seed=5)
    state = np.array([45.5, 12.25, 0.5, -1.0])
    a.set_state(state)
    np.testing.assert_array_equal(a.get_state(), state)
    b.set_state(a.get_state())
    assert np.array_equal(a.render(), b.render())
    with pytest.raises(ValueError, match="shape"):
        a.set_state(np.zeros(3))


def test_frame_is_upright_and_shows_the_dot():
    t = WallTask(image_size=64)  # 1 px per unit
    t.reset(seed=0)
    t.set_state(np.array([16.0, 50.0, 0.0, 0.0]))  # upper-left room in world coordinates
    frame = t.render().astype(int)
    row, col = 64 - 50, 16
    assert frame[row, col, 0] > 180 and frame[row, col, 1] < 100  # red dot
    assert frame[64 - 14, 16, 1] > 200  # the mirrored point stays background
    assert frame[5, 32].max() < 100  # wall above the door
    assert frame[64 - int(DOOR_CENTRE), 32].min() > 200  # the door is open


def test_wall_blocks_outside_the_door():
    t = WallTask(image_size=32)
    t.reset(seed=0)
    t.set_state(np.array([20.0, 10.0, 0.0, 0.0]))
    for _ in range(20):
        t.step(np.array([1.0, 0.0]))
    x, y, vx, _ = t.get_state()
    assert x == pytest.approx(LEFT_FACE) and y == pytest.approx(10.0) and vx == 0.0
    # From the right room moving left, and diagonally into the wall (slides, never crosses).
    t.set_state(np.array([50.0, 50.0, 0.0, 0.0]))
    for _ in range(30):
        t.step(np.array([-1.0, 0.2]))
        assert t.get_state()[0] >= WALL_X + WALL_HALF_WIDTH + DOT_RADIUS - 1e-9


def test_random_walks_cross_only_through_the_door():
    t = WallTask(image_size=32)
    rng = np.random.default_rng(0)
    crossings = 0
    for episode in range(40):
        t.reset(seed=episode)
        for _ in range(200):
            p = t.get_state()[:2]
            # Bias towards the wall so that crossings actually happen.
            a = rng.uniform(-1, 1, 2) + np.array([0.3 * np.sign(WALL_X - p[0]), 0.0])
            t.step(a)
            q = t.get_state()[:2]
            in_wall = LEFT_FACE < q[0] < WALL_X + WALL_HALF_WIDTH + DOT_RADIUS
            in_door = DOOR_Y[0] + DOT_RADIUS <= q[1] <= DOOR_Y[1] - DOT_RADIUS
            assert not in_wall or in_door, f"dot inside the wall at {q}"
            if (p[0] - WALL_X) * (q[0] - WALL_X) < 0:
                crossings += 1
                y = p[1] + (q[1] - p[1]) * (WALL_X - p[0]) / (q[0] - p[0])
                assert DOOR_Y[0] + DOT_RADIUS <= y <= DOOR_Y[1] - DOT_RADIUS
    assert crossings > 5  # the door is passable


def test_door_lets_the_dot_through():
    t = WallTask(image_size=32)
    t.reset(seed=0)
    t.set_state(np.array([10.0, DOOR_CENTRE, 0.0, 0.0]))
    assert t.room(t.get_state()) == 0
    for _ in range(20):
        t.step(np.array([1.0, 0.0]))
    assert t.room(t.get_state()) == 1


def test_sample_goal_is_in_the_opposite_room():
    t = WallTask(image_size=32)
    rng = np.random.default_rng(0)
    for seed in range(30):
        t.reset(seed=seed)
        before = t.get_state()
        goal = t.sample_goal(rng)
        assert goal.shape == (4,) and np.all(goal[2:] == 0)
        assert t.room(goal) != t.room(before)
        np.testing.assert_array_equal(t.get_state(), before)  # sampling changes nothing
        g = t.sample_goal(np.random.default_rng(seed))
        np.testing.assert_array_equal(g, t.sample_goal(np.random.default_rng(seed)))


def test_sample_start_goal_keeps_dinowm_clearance_in_opposite_rooms():
    rng = np.random.default_rng(0)
    pairs = [WallTask.sample_start_goal(rng, margin=DINOWM_MARGIN) for _ in range(400)]
    lo, hi = BORDER + DOT_RADIUS + DINOWM_MARGIN, CANVAS - BORDER - DOT_RADIUS - DINOWM_MARGIN
    for start, goal in pairs:
        assert start.shape == goal.shape == (4,) and not start[2:].any() and not goal[2:].any()
        assert WallTask.room(start) != WallTask.room(goal)
        for s in (start, goal):
            assert lo <= s[0] <= hi and lo <= s[1] <= hi
            assert abs(s[0] - WALL_X) >= WALL_HALF_WIDTH + DOT_RADIUS + DINOWM_MARGIN  # clear of the wall
    starts = np.array([p[0] for p in pairs])
    assert {WallTask.room(s) for s in starts} == {0, 1}  # either room starts
    xs = starts[:, 0][starts[:, 0] < WALL_X]  # the clearance binds: no start nearer the wall than it
    assert xs.max() > LEFT_FACE - DINOWM_MARGIN - 0.5
    whole = np.array([WallTask.sample_start_goal(rng)[0] for _ in range(400)])
    assert np.abs(whole[:, 0] - WALL_X).min() < WALL_HALF_WIDTH + DOT_RADIUS + DINOWM_MARGIN  # margin 0: whole room
    a = WallTask.sample_start_goal(np.random.default_rng(5), margin=DINOWM_MARGIN)
    b = WallTask.sample_start_goal(np.random.default_rng(5), margin=DINOWM_MARGIN)
    np.testing.assert_array_equal(np.stack(a), np.stack(b))
    with pytest.raises(ValueError, match="margin"):
        WallTask.sample_start_goal(rng, margin=20.0)


def test_reset_starts_in_both_rooms():
    t = WallTask(image_size=32)
    rooms = set()
    for seed in range(20):
        t.reset(seed=seed)
        rooms.add(t.room(t.get_state()))
    assert rooms == {0, 1}


def test_success_and_failure_states():
    t = WallTask(image_size=32)
    t.reset(seed=1)
    goal = t.sample_goal(np.random.default_rng(0))
    assert not t.is_success(goal)  # the goal is in the other room
    t.set_state(goal)
    assert t.is_success(goal)
    t.set_state(goal + np.array([3.0, 0.0, 0.0, 0.0]))
    assert t.is_success(goal)  # within 4.5 units
    t.set_state(goal + np.array([3.5, 3.5, 0.0, 0.0]))
    assert not t.is_success(goal)  # 4.95 units away


def test_active_goal():
    t = WallTask(image_size=32)
    t.reset(seed=0)
    with pytest.raises(ValueError, match="goal"):
        t.is_success()
    np.testing.assert_array_equal(t.probe_groups()["goal"], np.zeros(2, np.float32))
    goal = t.sample_goal(np.random.default_rng(1))
    t.set_goal(goal)
    np.testing.assert_allclose(t.probe_groups()["goal"], goal[:2], rtol=1e-6)
    assert t.is_success() is False and t.step(np.zeros(2)).reward == 0.0
    t.set_state(goal)
    assert t.is_success() is True and t.step(np.zeros(2)).reward == 1.0
