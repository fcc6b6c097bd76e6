"""Tests of the shared task description (``TaskSpec``) across every registered task."""

from __future__ import annotations

import pytest

from tcwm_gym.tasks import task_spec
from tcwm_gym.tasks.base import TaskSpec, indexed_names
from tcwm_gym.tasks.registry import task_names


@pytest.mark.parametrize("name", task_names())
def test_every_task_names_each_proprio_dim_once(name):
    labels = task_spec(name).proprio_labels()
    assert len(labels) == task_spec(name).proprio_dim and len(set(labels)) == len(labels)


def test_indexed_names_and_the_fallback_labels():
    assert indexed_names([("pos", 2), ("vel", 1)]) == ("pos[0]", "pos[1]", "vel[0]")
    spec = TaskSpec(name="t", family="navigation", action_dim=1, proprio_dim=3, state_dim=3)
    assert spec.proprio_labels() == ("p0", "p1", "p2")


def test_robosuite_names_locate_the_end_effector_quaternion():
    # The 43-D robomimic vector: 4 x 7 joint values, then eef_pos (3) and eef_quat (4) at 31..34.
    labels = task_spec("can").proprio_labels()
    assert labels[31] == "robot0_eef_quat[0]" and labels[28] == "robot0_eef_pos[0]"
