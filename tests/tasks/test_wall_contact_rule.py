"""DINO-WM's wall contact rule (``tcwm_gym/tasks/wall_contact.py``, ``WallTask(contact="dinowm")``): stop, push back."""

import numpy as np
import pytest

from tcwm_gym.tasks.wall import _HI, _LO, DOOR_Y, DOT_RADIUS, WALL_HALF_WIDTH, WALL_X, WallTask, _move
from tcwm_gym.tasks.wall_contact import PUSHBACK, dinowm_move

FACE_L = WALL_X - WALL_HALF_WIDTH - DOT_RADIUS  # where the centre meets the wall from the left room
FACE_R = WALL_X + WALL_HALF_WIDTH + DOT_RADIUS
DOOR = (DOOR_Y[0] + DOT_RADIUS, DOOR_Y[1] - DOT_RADIUS)


def test_free_steps_are_the_same_under_both_rules():
    rng = np.random.default_rng(0)
    for _ in range(200):
        p = np.array([rng.uniform(_LO + 3, FACE_L - 3), rng.uniform(_LO + 3, _HI - 3)])
        d = rng.uniform(-1.0, 1.0, 2)
        np.testing.assert_allclose(dinowm_move(p, d), _move(p, d))


def test_a_wall_hit_stops_at_the_crossing_and_pushes_back_without_sliding():
    p, d = np.array([20.0, 10.0]), np.array([10.0, 2.0])
    y_cross = 10.0 + 2.0 * (FACE_L - 20.0) / 10.0
    np.testing.assert_allclose(dinowm_move(p, d), [FACE_L - PUSHBACK, y_cross + PUSHBACK])
    slid = _move(p, d)  # the default rule slides the rest of the step along the face
    assert slid[0] == pytest.approx(FACE_L) and slid[1] == pytest.approx(12.0)
    # From the right room the push-back is to the right, and still +0.5 in y whatever the motion.
    out = dinowm_move(np.array([40.0, 50.0]), np.array([-6.0, -2.0]))
    assert out[0] == pytest.approx(FACE_R + PUSHBACK) and out[1] > 50.0 - 2.0


def test_the_door_lets_the_dot_through_and_its_edges_stop_it():
    through = dinowm_move(np.array([26.0, 30.0]), np.array([12.0, 0.0]))  # straight through the door
    np.testing.assert_allclose(through, [38.0, 30.0])
    # Inside the door, a step up through its top edge hits the upper wall piece's underside.
    out = dinowm_move(np.array([32.0, 32.0]), np.array([0.0, 4.0]))
    np.testing.assert_allclose(out, [32.0 + PUSHBACK, DOOR[1] - PUSHBACK])
    out = dinowm_move(np.array([32.0, 28.0]), np.array([0.0, -4.0]))
    np.testing.assert_allclose(out, [32.0 + PUSHBACK, DOOR[0] + PUSHBACK])


def test_borders_push_back_and_the_dot_never_leaves_its_room():
    out = dinowm_move(np.array([10.0, _HI - 1.0]), np.array([0.0, 4.0]))
    np.testing.assert_allclose(out, [10.0 + PUSHBACK, _HI - PUSHBACK])
    rng = np.random.default_rng(1)
    p = np.array([15.0, 12.0])
    for _ in range(2000):  # a random walk with large steps: never inside the wall outside the door
        p = dinowm_move(p, rng.uniform(-2.0, 2.0, 2))
        assert _LO <= p[0] <= _HI and _LO <= p[1] <= _HI
        assert not (FACE_L < p[0] < FACE_R and not DOOR[0] <= p[1] <= DOOR[1])


def test_the_task_uses_the_rule_it_is_given():
    slide, dinowm = WallTask(image_size=16), WallTask(image_size=16, contact="dinowm")
    for task in (slide, dinowm):
        task.set_state(np.array([20.0, 10.0, 0.0, 0.0]))
        task.step(np.array([1.0, 0.2]))
        task.step(np.array([1.0, 0.2]))
        task.step(np.array([1.0, 0.2]))
        task.step(np.array([1.0, 0.2]))
        task.step(np.array([1.0, 0.2]))
    assert slide.get_state()[0] == pytest.approx(FACE_L)  # slid along the face
    assert dinowm.get_state()[0] == pytest.approx(FACE_L - PUSHBACK)  # pushed back off it
    assert "DINO-WM's contact" in dinowm.spec.source and "DINO-WM's contact" not in slide.spec.source
    with pytest.raises(ValueError, match="contact must be one of"):
        WallTask(contact="bounce")
