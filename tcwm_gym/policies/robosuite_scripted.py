"""Scripted demonstrators for the robosuite tasks (Lift, Can, Square).

Each policy is a small state machine over phases such as *approach -> descend -> grasp ->
lift*, driving the grip site with proportional control in OSC_POSE delta space. Poses are
read from the live simulator through :class:`~tcwm_gym.tasks.robosuite_base.RobosuiteTask`
(``eef_pos``, ``eef_mat``, ``object_pos`` ...). Per-episode randomness (Gaussian action
noise and small grasp offsets) comes only from the ``rng`` given to :meth:`reset`, so a
dataset is reproducible. Only successful episodes are kept (:meth:`accept`).

Frame conventions (robosuite 1.5.2 Panda): the fingers close along the grip site's x axis;
the OSC reference frame is the robot base, which is aligned with the world.
"""

from __future__ import annotations

import numpy as np

from tcwm_gym.policies.base import Policy

__all__ = [
    "RobosuiteScriptedPolicy",
    "LiftScriptedPolicy",
    "CanScriptedPolicy",
    "SquareScriptedPolicy",
    "wrap_angle",
    "nearest_symmetric_yaw",
    "down_rotation",
    "pose_action",
]

OPEN, CLOSE = -1.0, 1.0
POS_SCALE = 0.05  # metres per unit action (robosuite's OSC_POSE output_max)
ROT_SCALE = 0.5  # radians per unit action


def wrap_angle(a: float) -> float:
    """Wrap an angle to ``(-pi, pi]``."""
    return float((a + np.pi) % (2 * np.pi) - np.pi)


def nearest_symmetric_yaw(current: float, base: float, period: float) -> float:
    """The angle ``base + k * period`` closest to ``current`` (for symmetric grasps)."""
    k = np.round((current - base) / period)
    return float(base + k * period)


def down_rotation(finger_yaw: float) -> np.ndarray:
    """Grip-site rotation pointing straight down with the finger axis at ``finger_yaw``."""
    c, s = np.cos(finger_yaw), np.sin(finger_yaw)
    x = np.array([c, s, 0.0])
    z = np.array([0.0, 0.0, -1.0])
    return np.stack([x, np.cross(z, x), z], axis=1)


def _rotvec(r: np.ndarray) -> np.ndarray:
    """Axis-angle vector of a rotation matrix (stable away from pi)."""
    cos = np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    if angle < 1e-8:
        return np.zeros(3)
    axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    n = np.linalg.norm(axis)
    if n < 1e-8:  # angle ~ pi: pick the dominant diagonal axis
        axis = np.sqrt(np.clip((np.diag(r) + 1.0) / 2.0, 0.0, None))
        return axis * angle
    return axis / n * angle


def pose_action(
    pos: np.ndarray,
    mat: np.ndarray,
    target_pos: np.ndarray,
    target_mat: np.ndarray,
    grip: float,
    pos_gain: float = 1.5,
    rot_gain: float = 1.0,
) -> np.ndarray:
    """Proportional OSC_POSE action that moves ``(pos, mat)`` toward the target pose.

    Returns a ``float64`` action in ``[-1, 1]^7``.
    """
    dp = (np.asarray(target_pos) - pos) * pos_gain / POS_SCALE
    dr = _rotvec(np.asarray(target_mat) @ np.asarray(mat).T) * rot_gain / ROT_SCALE
    return np.clip(np.concatenate([dp, dr, [grip]]), -1.0, 1.0)


def _yaw_of(mat: np.ndarray, axis: int = 0) -> float:
    """Heading in the xy plane of one column of a rotation matrix."""
    return float(np.arctan2(mat[1, axis], mat[0, axis]))


class RobosuiteScriptedPolicy(Policy):
    """Shared machinery: phase bookkeeping, noise and the pose controller.

    Args:
        task: task id (``lift``, ``can`` or ``square``); informational.
        noise: standard deviation of the Gaussian noise added to the six arm actions.
    """

    name = "scripted"
    phases: tuple[str, ...] = ()

    def __init__(self, task: str = "", noise: float = 0.05) -> None:
        if noise < 0:
            raise ValueError(f"noise must be >= 0, got {noise}")
        self.task_name = task
        self.noise = float(noise)
        self._rng = np.random.default_rng(0)
        self.phase = self.phases[0] if self.phases else ""
        self._t = 0  # steps spent in the current phase

    def reset(self, task, rng: np.random.Generator) -> None:  # type: ignore[override]
        self._rng = rng
        self.phase = self.phases[0]
        self._t = 0
        self._setup(task)

    def _setup(self, task) -> None:
        """Per-episode choices (grasp offsets, target yaw) drawn from ``self._rng``."""

    def _goto(self, phase: str) -> None:
        self.phase = phase
        self._t = 0

    def act(self, task) -> np.ndarray:  # type: ignore[override]
        action = self._control(task)
        self._t += 1
        if self.noise > 0:
            action[:6] += self._rng.normal(0.0, self.noise, 6)
        return np.clip(action, -1.0, 1.0).astype(np.float32)

    def _control(self, task) -> np.ndarray:
        raise NotImplementedError

    @staticmethod
    def _rot_err(task, target_mat: np.ndarray) -> float:
        """Angle in radians between the grip site's orientation and ``target_mat``."""
        return float(np.linalg.norm(_rotvec(target_mat @ task.eef_mat().T)))

    def _move(self, task, target_pos: np.ndarray, target_mat: np.ndarray, grip: float,
              pos_gain: float = 1.5) -> np.ndarray:
        return pose_action(task.eef_pos(), task.eef_mat(), target_pos, target_mat, grip, pos_gain)

    def accept(self, episode_return: float, success: bool | None) -> bool:
        """Keep successful demonstrations only."""
        return bool(success)


class LiftScriptedPolicy(RobosuiteScriptedPolicy):
    """Approach above the cube, descend, close, lift.

    With ``regrasp`` (off for the default demos, on for ``--policy recovery``), a lift that
    leaves the cube on the table (the hand rose 3 cm, the cube under 1 cm) opens the fingers
    and starts again from the approach.
    """

    phases = ("approach", "descend", "grasp", "lift")
    hover = 0.08
    lift_height = 0.15
    regrasp = False

    def _setup(self, task) -> None:
        self.offset = np.array([*self._rng.uniform(-0.004, 0.004, 2), self._rng.uniform(-0.006, 0.0)])

    def _grasp_mat(self, task) -> np.ndarray:
        # A cube face is graspable every 90 degrees; pick the one nearest the fingers now.
        cube_yaw = _yaw_of(task.object_mat())
        yaw = nearest_symmetric_yaw(_yaw_of(task.eef_mat()), cube_yaw, np.pi / 2)
        return down_rotation(yaw)

    def _control(self, task) -> np.ndarray:
        eef, obj = task.eef_pos(), task.object_pos() + self.offset
        if self.phase == "approach":
            self._mat = self._grasp_mat(task)
            target = obj + [0, 0, self.hover]
            err = target - eef
            aligned = self._rot_err(task, self._mat) < 0.05
            if np.linalg.norm(err[:2]) < 0.01 and abs(err[2]) < 0.02 and aligned or self._t > 60:
                self._goto("descend")
            return self._move(task, target, self._mat, OPEN)
        if self.phase == "descend":
            err = obj - eef
            if np.linalg.norm(err) < 0.008 or self._t > 40:
                self._goto("grasp")
            return self._move(task, obj, self._mat, OPEN)
        if self.phase == "grasp":
            if self._t >= 8:
                self._lift_from = eef.copy()
                self._obj_from = task.object_pos()
                self._goto("lift")
            return self._move(task, obj, self._mat, CLOSE)
        if self.regrasp and self._missed(task):
            self._goto("approach")
            return self._move(task, eef + [0, 0, 0.03], self._mat, OPEN)
        target = self._lift_from + [0, 0, self.lift_height]
        return self._move(task, target, self._mat, CLOSE)

    def _missed(self, task) -> bool:
        """The hand rose 3 cm from the grasp and the cube did not follow (under 1 cm)."""
        rose = task.eef_pos()[2] - self._lift_from[2]
        return bool(rose > 0.03 and task.object_pos()[2] - self._obj_from[2] < 0.01)


class CanScriptedPolicy(RobosuiteScriptedPolicy):
    """Grasp the can, carry it high over the bin wall, lower it into its section, release."""

    phases = ("approach", "descend", "grasp", "lift", "carry", "lower", "release", "retreat")
    carry_z = 1.06

    def _setup(self, task) -> None:
        self.offset = np.array([*self._rng.uniform(-0.004, 0.004, 2), self._rng.uniform(-0.01, 0.0)])
        # The section centre (0.20, 0.40) is at the edge of the Panda's reach (elbow at its
        # limit); drop nearer the robot, still well inside the section (x>0.10, y>0.28).
        self.drop = np.array([-0.045, -0.05, 0.0]) + [*self._rng.uniform(-0.01, 0.01, 2), 0.0]
        # The can is round: keep the fingers' current heading, only level the gripper.
        self._mat = down_rotation(_yaw_of(task.eef_mat()))

    def _control(self, task) -> np.ndarray:
        eef, obj = task.eef_pos(), task.object_pos() + self.offset
        goal = task.target_pos() + self.drop
        if self.phase == "approach":
            target = obj + [0, 0, 0.1]
            err = target - eef
            if np.linalg.norm(err[:2]) < 0.01 and abs(err[2]) < 0.02 or self._t > 60:
                self._goto("descend")
            return self._move(task, target, self._mat, OPEN)
        if self.phase == "descend":
            if np.linalg.norm(obj - eef) < 0.01 or self._t > 40:
                self._goto("grasp")
            return self._move(task, obj, self._mat, OPEN)
        if self.phase == "grasp":
            if self._t >= 8:
                self._goto("lift")
            return self._move(task, obj, self._mat, CLOSE)
        if self.phase == "lift":
            target = np.array([eef[0], eef[1], self.carry_z])
            if abs(target[2] - eef[2]) < 0.02 or self._t > 40:
                self._goto("carry")
            return self._move(task, target, self._mat, CLOSE)
        if self.phase == "carry":
            target = np.array([goal[0], goal[1], self.carry_z])
            if np.linalg.norm((target - eef)[:2]) < 0.015 or self._t > 100:
                self._goto("lower")
            return self._move(task, target, self._mat, CLOSE)
        if self.phase == "lower":
            target = np.array([goal[0], goal[1], goal[2] + 0.12])
            if abs(target[2] - eef[2]) < 0.015 or self._t > 40:
                self._hold = eef.copy()
                self._goto("release")
            return self._move(task, target, self._mat, CLOSE)
        if self.phase == "release":
            # The finger command ramps 0.2 per step: ~10 steps from closed to open.
            if self._t >= 12:
                self._goto("retreat")
            return self._move(task, self._hold, self._mat, OPEN)
        return self._move(task, self._hold + [0, 0, 0.15], self._mat, OPEN)


class SquareScriptedPolicy(RobosuiteScriptedPolicy):
    """Grasp the square nut by its handle, square it to the peg, lower it onto the peg."""

    phases = ("approach", "descend", "grasp", "lift", "carry", "lower", "release", "retreat", "recover")
    carry_z = 1.0  # nut centre height while carrying: clears the 0.95 m peg top
    # Handle headings allowed over the peg: toward the robot or sideways. Pointing away
    # (+x) would put the hand at x~0.28 m, at the edge of the Panda's reach.
    final_yaws = (np.pi, np.pi / 2, -np.pi / 2)

    def _setup(self, task) -> None:
        # Grip the outer part of the handle (it spans 0.044-0.079 m from the nut centre;
        # the handle site is at 0.054): a finger landing at the site can catch the ring.
        self.grip_along = self._rng.uniform(0.060, 0.066)
        self.offset = np.array([*self._rng.uniform(-0.002, 0.002, 2), self._rng.uniform(0.002, 0.005)])
        self._final_yaw: float | None = None

    def _nut_yaw(self, task) -> float:
        return _yaw_of(task.object_mat())

    def _control(self, task) -> np.ndarray:
        eef = task.eef_pos()
        handle = task.object_pos() + task.object_mat()[:, 0] * self.grip_along + self.offset
        if self.phase in ("lift", "carry", "lower") and task.gripper_opening() < 0.012:
            self._goto("recover")  # the fingers closed on nothing: the grasp missed or slipped
        if self.phase == "recover":
            if self._t >= 15:
                self._final_yaw = None
                self._goto("approach")
            return self._move(task, eef + [0, 0, 0.03], self._mat, OPEN)
        if self.phase == "approach":
            # Fingers close across the handle, i.e. along the nut's local y axis.
            yaw = nearest_symmetric_yaw(_yaw_of(task.eef_mat()), self._nut_yaw(task) + np.pi / 2, np.pi)
            self._mat = down_rotation(yaw)
            target = handle + [0, 0, 0.08]
            err = target - eef
            aligned = self._rot_err(task, self._mat) < 0.04
            if np.linalg.norm(err[:2]) < 0.006 and abs(err[2]) < 0.02 and aligned or self._t > 80:
                self._goto("descend")
            return self._move(task, target, self._mat, OPEN)
        if self.phase == "descend":
            if np.linalg.norm(handle - eef) < 0.006 or self._t > 40:
                self._goto("grasp")
            action = self._move(task, handle, self._mat, OPEN)
            action[2] = max(action[2], -0.5)  # a fast descent drags the hand off the handle
            return action
        if self.phase == "grasp":
            if self._t >= 12:
                self._goto("lift")
            return self._move(task, handle, self._mat, CLOSE)
        if self.phase == "release":
            if self._t >= 12:
                self._goto("retreat")
            return self._move(task, self._hold, self._mat, OPEN)
        if self.phase == "retreat":
            return self._move(task, self._hold + [0, 0, 0.15], self._mat, OPEN)
        nut, peg = task.object_pos(), task.target_pos()
        nut_yaw = self._nut_yaw(task)
        if self._final_yaw is None:
            self._final_yaw = min(self.final_yaws, key=lambda y: abs(wrap_angle(y - nut_yaw)))
        # While holding, turn the hand by the nut's remaining heading error (the nut turns
        # with it); the heading is frozen once released, or the hand would keep spinning.
        turn = wrap_angle(self._final_yaw - nut_yaw)
        self._mat = down_rotation(_yaw_of(task.eef_mat()) + turn)
        if self.phase == "lift":
            target = eef + [0, 0, self.carry_z - nut[2]]
            if abs(self.carry_z - nut[2]) < 0.02 or self._t > 60:
                self._goto("carry")
            return self._move(task, target, self._mat, CLOSE)
        # From here on, servo the nut (not the hand) onto the peg axis.
        shift = np.array([peg[0] - nut[0], peg[1] - nut[1], 0.0])
        if self.phase == "carry":
            target = eef + shift + [0, 0, self.carry_z - nut[2]]
            if np.linalg.norm(shift[:2]) < 0.003 and abs(turn) < 0.03 or self._t > 150:
                self._goto("lower")
            return self._move(task, target, self._mat, CLOSE)
        # lower
        target = eef + shift + [0, 0, max(-0.02, 0.86 - nut[2])]
        if nut[2] < 0.87 or self._t > 80:
            self._hold = eef.copy()
            self._mat = down_rotation(_yaw_of(task.eef_mat()))
            self._goto("release")
        return self._move(task, target, self._mat, CLOSE, pos_gain=1.0)
