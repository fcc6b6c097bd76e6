"""The robosuite task base: simulator set-up, rendering, 43-D proprio, state save/restore.

Lift, Can and Square (:mod:`tcwm_gym.tasks.robosuite_tasks`) all use robosuite 1.5.2 with a Panda arm and robomimic's default OSC_POSE controller,
so the 7-D action is a normalised delta pose (3 position, 3 axis-angle) plus the gripper
command (``-1`` open, ``+1`` close). Frames come from the fixed ``agentview`` camera with
shadows and reflections off (about half the render cost on Mesa llvmpipe); the setting is
recorded in ``spec.render_settings`` and used for data and deployment alike.

The proprioceptive vector is robomimic's 43-D low-dim robot state (paper Table A2), read
straight from the simulator so that it is also correct right after :meth:`set_state`.

Example:
    >>> from tcwm_gym.tasks.robosuite_tasks import LiftTask
    >>> task = LiftTask(image_size=64)
    >>> task.reset(seed=0)
    >>> task.proprio().shape
    (43,)
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import numpy as np

from tcwm_gym.tasks.base import StepResult, Task, TaskSpec

__all__ = ["RobosuiteTask", "RENDER_SETTINGS", "PROPRIO_KEYS", "PROPRIO_DIM"]

RENDER_SETTINGS: dict[str, Any] = {"shadows": False, "reflections": False, "skybox": True}
"""Fixed MuJoCo scene flags for every robosuite frame (data and deployment alike)."""

# robomimic's low-dim robot keys, in the order they are concatenated (43 values).
PROPRIO_KEYS: tuple[tuple[str, int], ...] = (
    ("robot0_joint_pos", 7),
    ("robot0_joint_pos_sin", 7),
    ("robot0_joint_pos_cos", 7),
    ("robot0_joint_vel", 7),
    ("robot0_eef_pos", 3),
    ("robot0_eef_quat", 4),
    ("robot0_eef_quat_site", 4),
    ("robot0_gripper_qpos", 2),
    ("robot0_gripper_qvel", 2),
)
PROPRIO_DIM = sum(n for _, n in PROPRIO_KEYS)
assert PROPRIO_DIM == 43, PROPRIO_DIM


def _quat_wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    return np.array([q[1], q[2], q[3], q[0]], dtype=np.float64)


class RobosuiteTask(Task):
    """Shared robosuite wrapper; subclasses name the env and their object / target bodies.

    The flat state is ``sim.get_state().flatten()`` (time, qpos, qvel) followed by the
    Panda gripper's 2-D command integrator (``gripper.current_action``): robosuite ramps
    the finger command by 0.2 per step, so without it a restored state would not step
    like the original.
    """

    env_name: ClassVar[str]
    spec: ClassVar[TaskSpec]

    def __init__(self, image_size: int = 128, terminate_on_success: bool = True) -> None:
        """Args:
            image_size: side of the square RGB frame.
            terminate_on_success: end the episode (``terminated=True``) at the first success,
                as robomimic's demonstrations do; ``False`` runs to ``max_steps``.
        """
        if image_size < 16:
            raise ValueError(f"image_size must be >= 16, got {image_size}; pass e.g. image_size=128")
        self.spec = dataclasses.replace(type(self).spec, image_size=int(image_size))
        self.terminate_on_success = bool(terminate_on_success)
        self._env: Any = None

    # -- simulator ---------------------------------------------------------------
    @property
    def env(self) -> Any:
        """The underlying robosuite environment (created on first access)."""
        if self._env is None:
            self._env = self._make_env()
        return self._env

    def _make_env(self) -> Any:
        import robosuite
        import robosuite.macros as macros

        # Camera observables would otherwise be bottom-up (OpenGL); we render ourselves
        # and flip explicitly, but keep the documented convention for anything else.
        macros.IMAGE_CONVENTION = "opencv"
        from robosuite import load_composite_controller_config

        controller = load_composite_controller_config(robot="Panda")
        arm_type = controller["body_parts"]["right"]["type"]
        if arm_type != "OSC_POSE":
            raise RuntimeError(f"expected robosuite's Panda default OSC_POSE arm, got {arm_type}")
        env = robosuite.make(
            self.env_name,
            robots="Panda",
            controller_configs=controller,
            has_renderer=False,
            has_offscreen_renderer=True,
            use_camera_obs=False,
            use_object_obs=True,
            camera_names=self.spec.camera,
            camera_heights=self.spec.image_size,
            camera_widths=self.spec.image_size,
            control_freq=20,
            horizon=self.spec.max_steps,
            ignore_done=True,
            reward_shaping=False,
            hard_reset=False,  # reuse the compiled model: reset ~10x faster, same layout
            seed=0,  # fixes the model-time randomness (e.g. the Lift cube's size)
        )
        low, high = env.action_spec
        if low.shape != (self.spec.action_dim,) or not (np.all(low == -1) and np.all(high == 1)):
            raise RuntimeError(f"{self.spec.name}: unexpected robosuite action spec {env.action_spec}")
        return env

    @property
    def _robot(self) -> Any:
        return self.env.robots[0]

    @property
    def _gripper(self) -> Any:
        return self._robot.gripper["right"]

    # -- episode control -----------------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        env = self.env
        if seed is not None:
            # robosuite shares one Generator between robot noise and object placement;
            # reseed it in place so every sampler sees the new stream.
            env.rng.bit_generator.state = np.random.default_rng(seed).bit_generator.state
        env.reset()
        self._configure_renderer()

    def step(self, action: np.ndarray) -> StepResult:
        a = self.check_action(action)
        _, reward, _, info = self.env.step(a)
        # mj_step leaves positions one substep behind qpos; refresh them so that frames,
        # proprio and success are functions of get_state() (and match after set_state).
        self.env.sim.forward()
        success = bool(self.env._check_success())
        info = dict(info)
        info["success"] = success
        return StepResult(reward=float(reward), terminated=success and self.terminate_on_success, info=info)

    # -- observations --------------------------------------------------------------
    def _configure_renderer(self) -> None:
        import mujoco

        ctx = self.env.sim._render_context_offscreen
        ctx.scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = int(RENDER_SETTINGS["shadows"])
        ctx.scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = int(RENDER_SETTINGS["reflections"])
        ctx.scn.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = int(RENDER_SETTINGS["skybox"])

    def render(self) -> np.ndarray:
        sim = self.env.sim
        # Several robosuite envs in one process share the GL thread: select ours.
        sim._render_context_offscreen.gl_ctx.make_current()
        size = self.spec.image_size
        img = sim.render(camera_name=self.spec.camera, width=size, height=size)
        return np.ascontiguousarray(img[::-1], dtype=np.uint8)  # OpenGL rows are bottom-up

    def proprio_dict(self) -> dict[str, np.ndarray]:
        """robomimic's robot keys computed from the current simulator state."""
        import robosuite.utils.transform_utils as T

        robot, data = self._robot, self.env.sim.data
        qpos = data.qpos[robot._ref_joint_pos_indexes]
        site = robot.eef_site_id["right"]
        return {
            "robot0_joint_pos": qpos,
            "robot0_joint_pos_sin": np.sin(qpos),
            "robot0_joint_pos_cos": np.cos(qpos),
            "robot0_joint_vel": data.qvel[robot._ref_joint_vel_indexes],
            "robot0_eef_pos": data.site_xpos[site],
            # The legacy key is the eef *body* orientation; the site key is the grip site.
            "robot0_eef_quat": T.convert_quat(data.get_body_xquat(robot.robot_model.eef_name["right"]), "xyzw"),
            "robot0_eef_quat_site": T.mat2quat(data.site_xmat[site].reshape(3, 3)),
            "robot0_gripper_qpos": data.qpos[robot._ref_gripper_joint_pos_indexes["right"]],
            "robot0_gripper_qvel": data.qvel[robot._ref_gripper_joint_vel_indexes["right"]],
        }

    def proprio(self) -> np.ndarray:
        d = self.proprio_dict()
        return np.concatenate([d[k] for k, _ in PROPRIO_KEYS]).astype(np.float32)

    # -- poses used by probes and scripted policies ------------------------------
    def eef_pos(self) -> np.ndarray:
        """Grip-site position in the world frame."""
        return np.array(self.env.sim.data.site_xpos[self._robot.eef_site_id["right"]])

    def eef_mat(self) -> np.ndarray:
        """Grip-site rotation matrix (world frame)."""
        return np.array(self.env.sim.data.site_xmat[self._robot.eef_site_id["right"]]).reshape(3, 3)

    def gripper_opening(self) -> float:
        """Finger separation in joint units (about 0.08 open, ~0 closed on nothing)."""
        q = self.env.sim.data.qpos[self._robot._ref_gripper_joint_pos_indexes["right"]]
        return float(q[0] - q[1])

    @property
    def _object_body_id(self) -> int:
        raise NotImplementedError

    def object_pos(self) -> np.ndarray:
        """Position of the manipulated object's body (cube / can / square nut)."""
        return np.array(self.env.sim.data.body_xpos[self._object_body_id])

    def object_quat(self) -> np.ndarray:
        """Orientation of the manipulated object, ``xyzw`` as in robosuite observations."""
        return _quat_wxyz_to_xyzw(self.env.sim.data.body_xquat[self._object_body_id])

    def object_mat(self) -> np.ndarray:
        """Rotation matrix of the manipulated object (world frame)."""
        return np.array(self.env.sim.data.body_xmat[self._object_body_id]).reshape(3, 3)

    @property
    def _object_joint(self) -> str:
        raise NotImplementedError

    def set_object_pose(self, pos: np.ndarray, quat_wxyz: np.ndarray | None = None) -> None:
        """Teleport the manipulated object (free joint) and recompute kinematics.

        Used to construct test states, e.g. a cube held high above the table.
        """
        q = np.array(self.env.sim.data.get_joint_qpos(self._object_joint), dtype=np.float64)
        q[:3] = pos
        if quat_wxyz is not None:
            q[3:7] = quat_wxyz
        self.env.sim.data.set_joint_qpos(self._object_joint, q)
        self.env.sim.forward()

    def goal_vector(self) -> np.ndarray:
        raise NotImplementedError

    def probe_groups(self) -> dict[str, np.ndarray]:
        obj = np.concatenate([self.object_pos(), self.object_quat()])
        return {
            "proprio": self.proprio(),
            "object": obj.astype(np.float32),
            "goal": self.goal_vector().astype(np.float32),
        }

    # -- state -----------------------------------------------------------------------
    def get_state(self) -> np.ndarray:
        sim_state = self.env.sim.get_state().flatten()
        grip = np.broadcast_to(np.asarray(self._gripper.current_action, dtype=np.float64), (2,))
        return np.concatenate([sim_state, grip]).astype(np.float64)

    def set_state(self, state: np.ndarray) -> None:
        s = np.asarray(state, dtype=np.float64).reshape(-1)
        if s.shape != (self.spec.state_dim,):
            raise ValueError(
                f"{self.spec.name}: state must have shape ({self.spec.state_dim},), got {s.shape}; "
                "pass a vector from get_state() of the same task"
            )
        sim = self.env.sim
        sim.set_state_from_flattened(s[:-2])
        sim.forward()
        self._gripper.current_action = s[-2:].copy()

    # -- evaluation protocol ----------------------------------------------------------
    def is_success(self, goal: np.ndarray | None = None) -> bool:
        return bool(self.env._check_success())

    def sample_goal(self, rng: np.random.Generator, max_tries: int = 3) -> np.ndarray:
        """A success state reached from the *current* state by the scripted policy.

        The scripted demonstrator is rolled out on the live simulator until
        :meth:`is_success` holds; that state is returned and the current state is restored.

        Raises:
            RuntimeError: if the scripted policy fails ``max_tries`` times in a row.
        """
        from tcwm_gym.policies.registry import make_policy

        start = self.get_state()
        policy = make_policy(self.spec.name, "scripted")
        try:
            for _ in range(max_tries):
                self.set_state(start)
                policy.reset(self, rng)
                for _ in range(self.spec.max_steps):
                    self.step(policy.act(self))
                    if self.is_success():
                        return self.get_state()
        finally:
            self.set_state(start)
        raise RuntimeError(f"{self.spec.name}: scripted policy found no success state in {max_tries} tries")

    def close(self) -> None:
        if self._env is not None:
            self._env.close()
            self._env = None
