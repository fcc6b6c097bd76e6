"""Tests of the PointMaze U-maze task on the real gymnasium-robotics/MuJoCo simulator."""

from __future__ import annotations

import json
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

from tcwm_gym.tasks import make_task, task_spec
from tcwm_gym.tasks.pointmaze import CAMERA, PointMazeTask

SIZE = 64


@pytest.fixture(scope="module")
def task():
    t = PointMazeTask(image_size=SIZE)
    t.reset(seed=0)
    yield t
    t.close()


@pytest.fixture(scope="module")
def other():
    t = PointMazeTask(image_size=SIZE)
    t.reset(seed=1)
    yield t
    t.close()


def _run(task: PointMazeTask, seed: int, actions: np.ndarray) -> tuple[list, np.ndarray]:
    task.reset(seed=seed)
    frames, states = [task.render()], [task.get_state()]
    for a in actions:
        task.step(a)
        frames.append(task.render())
        states.append(task.get_state())
    return frames, np.array(states)


def test_spec_and_cheap_constructor():
    spec = task_spec("pointmaze")
    assert (spec.action_dim, spec.proprio_dim, spec.state_dim) == (2, 4, 4)
    assert spec.family == "navigation" and spec.max_steps == 100 and spec.default_policy == "random"
    assert spec.success_threshold == 0.5 and "PointMaze_UMaze-v3" in spec.source
    assert spec.render_settings["camera_elevation"] == -90.0
    assert spec.render_settings["goal_marker"] is False and spec.intrinsic_success is False
    assert json.loads(json.dumps(dict(spec.render_settings))) == dict(spec.render_settings)
    t = make_task("pointmaze", image_size=32)
    assert t.spec.image_size == 32 and task_spec("pointmaze").image_size == 128
    assert t._env is None  # the simulator is built on first use
    with pytest.raises(RuntimeError, match="reset"):
        t.render()


def test_shapes_and_dtypes(task):
    task.reset(seed=0)
    res = task.step(np.array([0.3, -0.7]))
    assert isinstance(res.reward, float) and res.terminated is False
    frame = task.render()
    assert frame.shape == (SIZE, SIZE, 3) and frame.dtype == np.uint8
    p, s = task.proprio(), task.get_state()
    assert p.shape == (4,) and p.dtype == np.float32 and s.shape == (4,) and s.dtype == np.float64
    np.testing.assert_allclose(p, s, rtol=1e-6)
    groups = task.probe_groups()
    assert set(groups) == {"proprio", "goal"} and groups["goal"].shape == (2,)


def test_default_image_size_renders_128():
    t = PointMazeTask()
    try:
        t.reset(seed=0)
        assert t.render().shape == (128, 128, 3)
    finally:
        t.close()


def test_action_shape_is_checked_and_range_clipped(task):
    task.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        task.step(np.zeros(3))
    start = np.array([0.5, 1.0, 0.0, 0.0])
    task.set_state(start)
    task.step(np.array([4.0, -9.0]))
    clipped = task.get_state()
    task.set_state(start)
    task.step(np.array([1.0, -1.0]))
    np.testing.assert_array_equal(clipped, task.get_state())
    assert clipped[2] > 0 and clipped[3] < 0  # the force moved the ball


def test_deterministic_under_seed(task, other):
    actions = np.random.default_rng(0).uniform(-1, 1, (15, 2))
    f1, s1 = _run(task, 7, actions)
    f2, s2 = _run(other, 7, actions)
    np.testing.assert_array_equal(s1, s2)
    assert all(np.array_equal(a, b) for a, b in zip(f1, f2))
    _, s3 = _run(other, 8, actions)
    assert not np.allclose(s1[0], s3[0])


def test_reset_starts_in_a_free_cell(task):
    for seed in range(10):
        task.reset(seed=seed)
        s = task.get_state()
        assert task.is_free(s[:2]) and np.all(s[2:] == 0)


def test_state_round_trip_and_render(task, other):
    task.reset(seed=0)
    other.reset(seed=3)
    state = np.array([1.1, -0.9, 0.4, -0.2])
    task.set_state(state)
    np.testing.assert_array_equal(task.get_state(), state)
    other.set_state(task.get_state())
    assert np.array_equal(task.render(), other.render())
    with pytest.raises(ValueError, match="shape"):
        task.set_state(np.zeros(5))


def test_ball_is_visible_and_frame_upright(task):
    task.reset(seed=0)
    task.set_state(np.array([1.0, 1.0, 0.0, 0.0]))  # top-right free cell in world coordinates
    top_right = task.render().astype(int)
    task.set_state(np.array([1.0, -1.0, 0.0, 0.0]))  # bottom-right free cell
    bottom_right = task.render().astype(int)
    diff = np.abs(top_right - bottom_right).sum(-1)
    rows, cols = np.nonzero(diff > 30)
    assert rows.size > 10  # the ball is drawn
    top, bottom = rows < SIZE // 2, rows >= SIZE // 2
    assert top.any() and bottom.any() and np.all(cols > SIZE // 2)  # +x right
    # The ball at +y shows in the upper half: its (green) pixels there belong to top_right.
    r, c = rows[top][0], cols[top][0]
    assert top_right[r, c, 1] > top_right[r, c, 2]


def test_goal_marker_is_hidden(task):
    task.reset(seed=0)
    task.set_state(np.array([-1.0, -1.0, 0.0, 0.0]))
    task.set_goal(None)
    before = task.render()
    task.set_goal(np.array([1.0, 1.0, 0.0, 0.0]))
    try:
        assert np.array_equal(before, task.render())
    finally:
        task.set_goal(None)


def test_sample_goal_in_free_cells(task):
    task.reset(seed=0)
    before = task.get_state()
    rng = np.random.default_rng(0)
    cells = set()
    for _ in range(60):
        goal = task.sample_goal(rng)
        assert goal.shape == (4,) and np.all(goal[2:] == 0) and task.is_free(goal[:2])
        centre = task._env.maze.cell_rowcol_to_xy(np.array(task.cell_of(goal[:2])))
        assert np.all(np.abs(goal[:2] - centre) <= 0.25)
        cells.add(task.cell_of(goal[:2]))
    assert cells == set(task.free_cells()) and len(cells) == 7
    np.testing.assert_array_equal(task.get_state(), before)
    g1 = task.sample_goal(np.random.default_rng(5))
    np.testing.assert_array_equal(g1, task.sample_goal(np.random.default_rng(5)))


def test_success_and_failure_states(task):
    task.reset(seed=0)
    goal = np.array([1.0, 1.0, 0.0, 0.0])
    task.set_state(goal)
    assert task.is_success(goal)
    task.set_state(goal + np.array([0.3, -0.3, 0.0, 0.0]))  # 0.42 away
    assert task.is_success(goal)
    task.set_state(np.array([-1.0, -1.0, 0.0, 0.0]))
    assert not task.is_success(goal)
    with pytest.raises(ValueError, match="goal"):
        task.is_success()
    task.set_goal(goal)
    try:
        assert task.is_success() is False
        np.testing.assert_allclose(task.probe_groups()["goal"], goal[:2])
        task.set_state(goal)
        assert task.step(np.zeros(2)).reward == 1.0
    finally:
        task.set_goal(None)


def test_camera_is_fixed():
    assert CAMERA["elevation"] == -90.0 and CAMERA["azimuth"] == 90.0 and CAMERA["distance"] == 5.0


def test_substeps_stretch_one_step_as_dinowm_maze():
    """DINO-WM's maze steps MuJoCo 5 times per env step: the same 25 forces carry the ball ~5x as far."""
    moved = {}
    for k in (1, 5):
        t = PointMazeTask(image_size=16, substeps=k)
        t.reset(seed=0)
        t.set_state(np.array([-1.0, 1.0, 0.0, 0.0]))  # top arm, at rest, facing its open length along +x
        for _ in range(10):
            t.step(np.array([1.0, 0.0]))
        moved[k] = t.get_state()[0] + 1.0
        assert (k == 1) == ("MuJoCo steps per env step" not in t.spec.source)
        t.close()
    assert moved[1] > 0.0 and moved[5] > 3.0 * moved[1]
    with pytest.raises(ValueError, match="substeps"):
        PointMazeTask(substeps=0)
