"""Push-T: push a T-shaped block onto a target pose (gym-pusht ``gym_pusht/PushT-v0``).

The agent is a kinematic disc (radius 15 px) driven by a PD controller towards an
absolute target in ``[0, 512]^2``; our normalised action ``a in [-1, 1]^2`` maps to the
target ``(a + 1) * 256``.

Frames: the env's own 512x512 pygame drawing (walls, the fixed light-green goal zone,
the block and the agent; no action marker), resized to ``image_size`` with
``cv2.INTER_AREA``. We never call ``env.render()``, which crashes below a 96 px
visualisation width and draws the last action as a cross.

Proprio (5-D, our choice; the paper lists 5 without naming the components):
``(agent_x, agent_y, agent_vx, agent_vy, contact)`` — the pusher's position and
velocity (DINO-WM's Push-T proprio, 4-D) plus a tactile bit, ``1.0`` when the pusher
touches the block (within 1 px of its surface), else ``0.0``. Contact is what a real
pusher senses through its own force/torque sensor, it is a function of the state (so
restored states give the same proprio), and it is the one bit of body state that
explains why the agent's motion deviates from its command. Time or the commanded
target are *not* proprio and are not used.

Full state (10-D, float64):
``[agent_x, agent_y, block_x, block_y, block_angle, agent_vx, agent_vy,
block_vx, block_vy, block_omega]`` — DINO-WM's 7-D state followed by the block's
velocities, which the next physics substep integrates (so they belong to a restorable
state). ``block_x, block_y`` is the block's body origin (the env's convention, also
used by the goal pose) and ``block_angle`` lies in ``[0, 2 pi)``. ``set_state`` also
accepts DINO-WM's 5-D and 7-D states (missing velocities are zero).

``set_state`` rebuilds the pymunk space and sets the bodies directly (angle before
position: setting the angle rotates about the centre of gravity, which is why
gym-pusht's ``reset_to_state`` misplaces the block). So a restored state is an exact
function of the state vector; Chipmunk's warm-start contact caches are not part of
it, so a trajectory continued from a restored state *in contact* drifts from the
original one. :meth:`PushTTask.sample_goal` therefore rolls out on a scratch space and
puts the original one back untouched.

Example:
    >>> task = PushTTask(image_size=64)
    >>> task.reset(seed=0)
    >>> task.render().shape
    (64, 64, 3)
"""

from __future__ import annotations

import os
from dataclasses import replace
from typing import Any

import numpy as np

from tcwm_gym.tasks.base import StepResult, Task, TaskSpec

__all__ = ["PushTTask", "GOAL_STEPS", "SUCCESS_POSITION", "SUCCESS_ANGLE", "angle_diff"]

AGENT_RADIUS = 15.0
CONTACT_TOLERANCE = 1.0
"""Pixels between the pusher's surface and the block that still count as contact."""
SUCCESS_POSITION = 20.0
SUCCESS_ANGLE = np.pi / 9
GOAL_STEPS = 25
"""Env steps of scripted pushing between the current state and a sampled goal (DINO-WM)."""
_RAW = 512  # side of the env's drawing surface in pixels


def angle_diff(a: float, b: float) -> float:
    """The smaller of the two angles between ``a`` and ``b`` (radians, in ``[0, pi]``)."""
    d = abs(float(a) - float(b)) % (2 * np.pi)
    return min(d, 2 * np.pi - d)


class PushTTask(Task):
    """gym-pusht Push-T with normalised actions, a 5-D proprio and a restorable state.

    Args:
        image_size: side length of the rendered square frame in pixels.
    """

    spec = TaskSpec(
        name="pusht",
        family="pushing",
        action_dim=2,
        proprio_dim=5,
        proprio_names=("agent_x", "agent_y", "agent_vx", "agent_vy", "contact"),
        state_dim=10,
        image_size=128,
        camera="topdown_2d",
        render_settings={
            "raw_size": _RAW,
            "resize": "cv2.INTER_AREA",
            "goal_zone": True,
            "action_marker": False,
        },
        max_steps=200,
        default_policy="mixed",
        recipe="per episode 50/50: noisy scripted pushing or uniform random targets",
        success_threshold=SUCCESS_POSITION,
        source="gym-pusht gym_pusht/PushT-v0",
        intrinsic_success=True,
    )

    def __init__(self, image_size: int = 128) -> None:
        if image_size < 16:
            raise ValueError(f"image_size must be >= 16, got {image_size}")
        self.spec = replace(type(self).spec, image_size=image_size)
        self._env: Any = None
        self._goal: np.ndarray | None = None

    # -- simulator ---------------------------------------------------------
    def _ensure_env(self) -> Any:
        if self._env is None:
            os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
            import gymnasium as gym
            import gym_pusht  # noqa: F401  (registers gym_pusht/PushT-v0)

            env = gym.make("gym_pusht/PushT-v0", obs_type="state", render_mode="rgb_array")
            self._env = env.unwrapped
        return self._env

    def _require_reset(self) -> Any:
        if self._env is None or not hasattr(self._env, "space"):
            raise RuntimeError("pusht: call reset() before using the task")
        return self._env

    # -- episode control ---------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        self._ensure_env().reset(seed=seed)

    def step(self, action: np.ndarray) -> StepResult:
        env = self._require_reset()
        a = self.check_action(action)
        _, reward, terminated, _, info = env.step((a + 1.0) * (_RAW / 2))
        return StepResult(
            reward=float(reward),
            terminated=bool(terminated),
            info={"coverage": float(info["coverage"]), "success": bool(info["is_success"])},
        )

    def simulate(self, action: np.ndarray) -> None:
        """:meth:`step`'s physics alone: the PD-controlled pusher and the pymunk substeps.

        gym-pusht's ``step`` also computes the goal-zone coverage (a shapely polygon
        intersection) and an observation; both read the state without changing it, and
        they take about 40 % of a step, which the oracle's rollouts (hundreds of thousands of
        steps per plan) need not pay.
        """
        from pymunk.vec2d import Vec2d

        env = self._require_reset()
        target = (self.check_action(action) + 1.0) * (_RAW / 2)
        env.n_contact_points = 0
        env._last_action = target
        for _ in range(int(1 / (env.dt * env.control_hz))):  # as gym-pusht's step
            accel = env.k_p * (target - env.agent.position) + env.k_v * (Vec2d(0, 0) - env.agent.velocity)
            env.agent.velocity += accel * env.dt
            env.space.step(env.dt)

    # -- observations ------------------------------------------------------
    def render(self) -> np.ndarray:
        import cv2
        import pygame

        screen = self._require_reset()._draw()
        raw = pygame.image.tobytes(screen, "RGB")  # row-major, as the env draws it (y down)
        img = np.frombuffer(raw, dtype=np.uint8).reshape(_RAW, _RAW, 3)
        n = self.spec.image_size
        if n == _RAW:
            return img.copy()
        return cv2.resize(img, (n, n), interpolation=cv2.INTER_AREA)

    def proprio(self) -> np.ndarray:
        env = self._require_reset()
        contact = float(self._agent_block_distance() <= AGENT_RADIUS + CONTACT_TOLERANCE)
        return np.array([*env.agent.position, *env.agent.velocity, contact], dtype=np.float32)

    def get_state(self) -> np.ndarray:
        env = self._require_reset()
        a, b = env.agent, env.block
        return np.array(
            [*a.position, *b.position, b.angle % (2 * np.pi),
             *a.velocity, *b.velocity, b.angular_velocity],
            dtype=np.float64,
        )

    def set_state(self, state: np.ndarray) -> None:
        env = self._ensure_env()
        s = np.asarray(state, dtype=np.float64).reshape(-1)
        if s.shape not in ((5,), (7,), (10,)):
            raise ValueError(
                f"pusht: state must have shape (10,) (or DINO-WM's (5,)/(7,)), "
                f"got {np.shape(state)}"
            )
        s = np.concatenate([s, np.zeros(10 - s.size)])
        env._setup()  # a fresh space: no stale contacts from the previous configuration
        env.agent.position = (s[0], s[1])
        env.agent.velocity = (s[5], s[6])
        env.block.angle = s[4]  # angle first: it rotates about the centre of gravity
        env.block.position = (s[2], s[3])
        env.block.velocity = (s[7], s[8])
        env.block.angular_velocity = s[9]
        for body in (env.agent, env.block):
            env.space.reindex_shapes_for_body(body)
        env._last_action = None

    def probe_groups(self) -> dict[str, np.ndarray]:
        x, y, th = self.block_pose()
        gx, gy, gth = self.target_block_pose()
        return {
            "proprio": self.proprio(),
            "object": np.array([x, y, np.sin(th), np.cos(th)], dtype=np.float32),
            "goal": np.array([gx, gy, np.sin(gth), np.cos(gth)], dtype=np.float32),
        }

    # -- poses used by the scripted policy -----------------------------------
    def agent_position(self) -> np.ndarray:
        """The pusher's centre ``(x, y)`` in pixels."""
        return np.array(self._require_reset().agent.position, dtype=np.float64)

    def block_pose(self) -> np.ndarray:
        """The block's body origin and angle ``(x, y, angle)``."""
        b = self._require_reset().block
        return np.array([*b.position, b.angle % (2 * np.pi)], dtype=np.float64)

    def block_center(self) -> np.ndarray:
        """The block's centre of gravity in world pixels."""
        b = self._require_reset().block
        return np.array(b.local_to_world(b.center_of_gravity), dtype=np.float64)

    def block_keypoints(self) -> np.ndarray:
        """The 8 corners of the T in world pixels, ``(8, 2)``."""
        env = self._require_reset()
        return np.asarray(env.get_keypoints(env._block_shapes), dtype=np.float64)

    def target_block_pose(self) -> np.ndarray:
        """The block pose to push towards: the active goal's, else the env's goal zone."""
        if self._goal is not None:
            return self._goal[2:5].copy()
        return np.asarray(self._ensure_env().goal_pose, dtype=np.float64).copy()

    def block_center_at(self, pose: np.ndarray) -> np.ndarray:
        """The centre of gravity the block would have at ``pose = (x, y, angle)``."""
        cog = np.array(self._require_reset().block.center_of_gravity, dtype=np.float64)
        c, s = np.cos(pose[2]), np.sin(pose[2])
        return np.array([pose[0] + c * cog[0] - s * cog[1], pose[1] + s * cog[0] + c * cog[1]])

    def coverage(self) -> float:
        """Fraction of the env's goal zone covered by the block (the env's reward)."""
        return float(self._require_reset()._get_coverage())

    def _agent_block_distance(self) -> float:
        import shapely.geometry as sg
        from gym_pusht.envs.pusht import pymunk_to_shapely

        env = self._env
        block = pymunk_to_shapely(env.block, env.block.shapes)
        return float(block.distance(sg.Point(*env.agent.position)))

    # -- evaluation protocol -------------------------------------------------
    def set_goal(self, goal: np.ndarray | None) -> None:
        """Make ``goal`` the active goal (``probe_groups()["goal"]`` and the scripted policy)."""
        self._goal = None if goal is None else self._check_goal(goal)

    def sample_goal(self, rng: np.random.Generator) -> np.ndarray:
        """The state after :data:`GOAL_STEPS` steps of noisy scripted pushing from here.

        The rollout runs on a scratch copy of the simulation towards the env's goal zone;
        the task's state (contacts included) is left exactly as it was.
        """
        from tcwm_gym.policies.pusht_scripted import PushTScriptedPolicy

        env = self._require_reset()
        names = ("space", "agent", "block", "_block_shapes", "collision_handeler",
                 "n_contact_points", "_last_action")
        keep = {k: getattr(env, k) for k in names}
        active_goal, self._goal = self._goal, None
        try:
            self.set_state(self.get_state())
            policy = PushTScriptedPolicy(task="pusht")
            policy.reset(self, rng)
            for _ in range(GOAL_STEPS):
                self.step(policy.act(self))
            goal = self.get_state()
        finally:
            for k, v in keep.items():
                setattr(env, k, v)
            self._goal = active_goal
        return goal

    def is_success(self, goal: np.ndarray | None = None) -> bool:
        """Goal given: L2 of (agent, block) positions < 20 px and angle < pi/9 (DINO-WM).
        Goal ``None``: the env's own test, goal-zone coverage > 0.95."""
        env = self._require_reset()
        if goal is None:
            return bool(env._get_coverage() > env.success_threshold)
        g = self._check_goal(goal)
        cur = self.get_state()
        close = np.linalg.norm(cur[:4] - g[:4]) < SUCCESS_POSITION
        return bool(close and angle_diff(cur[4], g[4]) < SUCCESS_ANGLE)

    @staticmethod
    def _check_goal(goal: np.ndarray) -> np.ndarray:
        g = np.asarray(goal, dtype=np.float64).reshape(-1)
        if g.shape not in ((5,), (7,), (10,)):
            raise ValueError(
                f"pusht: goal must be a state (10,) (or (5,)/(7,)), got {np.shape(goal)}"
            )
        return g

    def close(self) -> None:
        if self._env is not None:
            self._env.close()
            self._env = None
