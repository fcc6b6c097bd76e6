"""Robosuite manipulation tasks: Lift, Can (PickPlaceCan) and Square (NutAssemblySquare).

Each class names its robosuite environment, its object and its goal vector; the shared
simulator plumbing (Panda, OSC_POSE, agentview frames, 43-D proprio) is
:class:`~tcwm_gym.tasks.robosuite_base.RobosuiteTask`.

Example:
    >>> task = LiftTask(image_size=64)
    >>> task.reset(seed=0)
    >>> task.proprio().shape
    (43,)
"""

from __future__ import annotations

import numpy as np

from tcwm_gym.tasks.base import TaskSpec, indexed_names
from tcwm_gym.tasks.robosuite_base import (PROPRIO_DIM, PROPRIO_KEYS, RENDER_SETTINGS, RobosuiteTask,
                                           _quat_wxyz_to_xyzw)

__all__ = ["RobosuiteTask", "LiftTask", "CanTask", "SquareTask", "RENDER_SETTINGS", "PROPRIO_KEYS"]


# state_dim = time + qpos + qvel + 2 gripper-command values; qpos holds the Panda's 7 arm
# and 2 finger joints plus a 7-D free joint per object in the model (Can's scene keeps all
# four grocery objects, Square's both nuts, parked out of the way).
_COMMON = dict(
    family="manipulation",
    action_dim=7,
    proprio_dim=PROPRIO_DIM,
    proprio_names=indexed_names(PROPRIO_KEYS),
    camera="agentview",
    render_settings=RENDER_SETTINGS,
    default_policy="scripted",
    source="robosuite 1.5.2 (Panda, OSC_POSE)",
    intrinsic_success=True,
)


class LiftTask(RobosuiteTask):
    """Lift the red cube more than 4 cm above the table."""

    env_name = "Lift"
    spec = TaskSpec(
        name="lift",
        state_dim=1 + 16 + 15 + 2,
        max_steps=200,
        recipe="scripted Panda pick-up demos with per-episode noise, successful episodes only",
        **_COMMON,
    )

    @property
    def _object_body_id(self) -> int:
        return self.env.cube_body_id

    @property
    def _object_joint(self) -> str:
        return self.env.cube.joints[0]

    def goal_vector(self) -> np.ndarray:
        """Grip-site-to-cube vector (robosuite's ``gripper_to_cube_pos``)."""
        return self.object_pos() - self.eef_pos()


class CanTask(RobosuiteTask):
    """Pick the can from the left bin and place it in its section of the right bin."""

    env_name = "PickPlaceCan"
    spec = TaskSpec(
        name="can",
        state_dim=1 + (9 + 4 * 7) + (9 + 4 * 6) + 2,
        max_steps=400,
        recipe="scripted Panda pick-and-place demos with per-episode noise, successful episodes only",
        **_COMMON,
    )

    @property
    def _object_body_id(self) -> int:
        env = self.env
        return env.obj_body_id[env.objects[env.object_id].name]

    @property
    def _object_joint(self) -> str:
        return self.env.objects[self.env.object_id].joints[0]

    def target_pos(self) -> np.ndarray:
        """Centre of the can's section of the target bin (bottom height)."""
        return np.array(self.env.target_bin_placements[self.env.object_id])

    def goal_vector(self) -> np.ndarray:
        # The target bin is not rotated; its quaternion is the identity (xyzw).
        return np.concatenate([self.target_pos(), [0.0, 0.0, 0.0, 1.0]])


class SquareTask(RobosuiteTask):
    """Fit the square nut onto the square peg."""

    env_name = "NutAssemblySquare"
    spec = TaskSpec(
        name="square",
        state_dim=1 + (9 + 2 * 7) + (9 + 2 * 6) + 2,
        max_steps=400,
        recipe="scripted Panda nut-on-peg demos with per-episode noise, successful episodes only",
        **_COMMON,
    )

    @property
    def _object_body_id(self) -> int:
        env = self.env
        return env.obj_body_id[env.nuts[env.nut_id].name]

    @property
    def _object_joint(self) -> str:
        return self.env.nuts[self.env.nut_id].joints[0]

    def handle_pos(self) -> np.ndarray:
        """Position of the nut's handle site (where it is grasped)."""
        env = self.env
        return np.array(env.sim.data.site_xpos[env.object_site_ids[env.nut_id]])

    def target_pos(self) -> np.ndarray:
        """Position of the square peg's body (its centre, 10 cm below the top)."""
        return np.array(self.env.sim.data.body_xpos[self.env.peg1_body_id])

    def target_quat(self) -> np.ndarray:
        return _quat_wxyz_to_xyzw(self.env.sim.data.body_xquat[self.env.peg1_body_id])

    def goal_vector(self) -> np.ndarray:
        return np.concatenate([self.target_pos(), self.target_quat()])
