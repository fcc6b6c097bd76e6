"""ReachStats on the real Lift simulator: reach distance, push, lift and closed-at-object steps."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

from agents.episode_stats import NEAR_M, ReachStats
from tcwm_gym.tasks import make_task


@pytest.fixture(scope="module")
def lift():
    t = make_task("lift", image_size=32)
    yield t
    t.close()


def test_only_manipulation_tasks_get_stats(lift):
    wall = make_task("wall")
    wall.reset(seed=0)
    assert ReachStats.for_task(wall) is None
    lift.reset(seed=0)
    assert isinstance(ReachStats.for_task(lift), ReachStats)


def test_a_push_and_a_lift_are_measured_from_the_episode_start(lift):
    lift.reset(seed=1)
    stats = ReachStats.for_task(lift)
    start = lift.object_pos().copy()
    far = float(np.linalg.norm(lift.eef_pos() - start))
    assert stats.result()["min_eef_object_m"] == pytest.approx(far, abs=1e-4)
    lift.set_object_pose(start + [0.03, 0.04, 0.0])  # pushed 5 cm over the table
    stats.update(lift)
    lift.set_object_pose(start + [0.0, 0.0, 0.07])  # raised 7 cm, back over its start
    stats.update(lift)
    r = stats.result()
    assert r["object_moved_m"] == pytest.approx(0.05, abs=2e-3)  # the largest excursion, not the last
    assert r["object_raised_m"] == pytest.approx(0.07, abs=2e-3)
    assert r["closed_near_steps"] == 0  # the open gripper is nowhere near it


def test_the_closest_approach_and_closed_steps_next_to_the_object(lift):
    lift.reset(seed=2)
    stats = ReachStats.for_task(lift)
    for _ in range(15):  # close the fingers on nothing
        lift.step(np.r_[np.zeros(6), 1.0])
    assert lift.gripper_opening() < 0.06
    lift.set_object_pose(lift.eef_pos() + [0.0, 0.0, -0.005])  # the cube right at the closed fingers
    stats.update(lift)
    r = stats.result()
    assert r["min_eef_object_m"] < NEAR_M and r["closed_near_steps"] == 1
