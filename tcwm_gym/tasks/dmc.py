"""DeepMind Control Suite tasks: reacher-easy, cheetah-run and hopper-hop.

All three share :class:`DMCTask`, a thin layer over ``dm_control.suite.load`` that

* repeats every action for ``ACTION_REPEAT = 2`` control steps (as TD-MPC2 / DrQ do for
  DMC) and sums the reward over the repeat, so an episode of dm-control's 1000 control
  steps is ``max_steps = 500`` task steps and returns stay on the usual 0-1000 scale;
* returns the flattened dm-control observation dict, in sorted key order, as proprio
  (reacher: position 2 + to_target 2 + velocity 2 = 6; cheetah: position 8 + velocity 9
  = 17; hopper: position 6 + velocity 7 + touch 2 = 15; paper Table A1);
* renders camera 0 with shadows and reflections off (about 10 ms instead of 30-40 ms
  per step at 128 px on Mesa llvmpipe), a setting fixed for data and deployment alike.

The dm-control time limit is disabled (``time_limit=inf``): dm-control would otherwise
silently reset the episode on the step after the limit. Episode length is the
collector's business and follows ``spec.max_steps``.

Example:
    >>> from tcwm_gym.tasks import make_task
    >>> task = make_task("cheetah", image_size=64)
    >>> task.reset(seed=0)
    >>> task.proprio().shape, task.render().shape
    ((17,), (64, 64, 3))
"""

from __future__ import annotations

import dataclasses
from typing import Any

import mujoco
import numpy as np

from tcwm_gym.tasks.base import StepResult, Task, TaskSpec, indexed_names

__all__ = ["DMCTask", "ReacherTask", "CheetahTask", "HopperTask", "ACTION_REPEAT"]

ACTION_REPEAT = 2
"""Control steps per task step; the reward is summed over the repeat."""

_RENDER_SETTINGS = {
    "camera_id": 0,
    "shadows": False,
    "reflections": False,
    "action_repeat": ACTION_REPEAT,
    "note": "model.light_castshadow[:] = 0 and model.mat_reflectance[:] = 0 after load",
}

_RECIPE = (
    "state-based SB3 SAC expert (trained by tcwm_gym.policies.dmc_expert on proprio) "
    "+ Gaussian exploration noise (std 0.2), episodes of 500 steps (action repeat 2); "
    "episodes kept only if return > 0.75 x median (1.25 x median when negative)"
)


def _dmc_spec(name: str, action_dim: int, obs_parts: dict[str, int], state_dim: int, camera: str,
              source: str) -> TaskSpec:
    # proprio() concatenates dm-control's observation dict in sorted key order.
    parts = sorted(obs_parts.items())
    return TaskSpec(
        name=name,
        family="dmc",
        action_dim=action_dim,
        proprio_dim=sum(n for _, n in parts),
        proprio_names=indexed_names(parts),
        state_dim=state_dim,
        image_size=128,
        camera=camera,
        render_settings=dict(_RENDER_SETTINGS),
        max_steps=500,
        default_policy="expert",
        recipe=_RECIPE,
        success_threshold=0.15,
        source=source,
    )


class DMCTask(Task):
    """Base class of the dm-control tasks; subclasses set ``spec``, ``domain``, ``dmc_task``.

    Args:
        image_size: side of the rendered square frame in pixels.
        goal_steps: random-action task steps from the current state that
            :meth:`sample_goal` rolls out to reach a goal state.
    """

    domain: str = ""
    dmc_task: str = ""

    def __init__(self, image_size: int = 128, goal_steps: int = 25) -> None:
        if int(image_size) != image_size or image_size < 16:
            raise ValueError(f"image_size must be an integer >= 16, got {image_size!r}")
        if goal_steps < 1:
            raise ValueError(f"goal_steps must be >= 1, got {goal_steps}")
        self.spec = dataclasses.replace(type(self).spec, image_size=int(image_size))
        self.goal_steps = int(goal_steps)
        self._env: Any = None  # dm_control.rl.control.Environment, built on first reset
        self._entropy = np.random.default_rng()  # seeds for reset(seed=None) only
        self._steps = 0
        self._wrap: np.ndarray | None = None  # qpos indices of unlimited hinge joints

    # -- simulator -------------------------------------------------------------
    def _require_env(self) -> Any:
        if self._env is None:
            raise RuntimeError(f"{self.spec.name}: call reset() before using the task")
        return self._env

    @property
    def physics(self) -> Any:
        """The dm-control ``Physics`` (raises before the first ``reset``)."""
        return self._require_env().physics

    def _build(self) -> None:
        from dm_control import suite  # heavy import, kept out of module import time

        self._env = suite.load(
            self.domain, self.dmc_task, task_kwargs={"random": 0, "time_limit": float("inf")}
        )
        model = self._env.physics.model
        model.light_castshadow[:] = 0  # fixed render setting: no shadows ...
        model.mat_reflectance[:] = 0.0  # ... and no floor reflections (speed)
        # Every joint has one dof here, so joint index == qpos index.
        hinge, free = mujoco.mjtJoint.mjJNT_HINGE, model.jnt_limited == 0
        self._wrap = np.flatnonzero((model.jnt_type == hinge) & free)

    def reset(self, seed: int | None = None) -> None:
        if self._env is None:
            self._build()
        if seed is None:
            seed = int(self._entropy.integers(2**31 - 1))
        # dm-control draws the initial state from task.random; reseed it per episode so
        # the same seed gives the same episode no matter what ran before.
        self._env.task._random = np.random.RandomState(int(seed))
        self._env.reset()
        self._steps = 0

    def step(self, action: np.ndarray) -> StepResult:
        a = self.check_action(action)
        env = self._require_env()
        reward = 0.0
        for _ in range(ACTION_REPEAT):
            reward += float(env.step(a).reward or 0.0)
        # dm-control leaves acceleration-stage sensors (hopper's touch) one substep
        # stale; recompute them so that proprio is a function of get_state() alone.
        env.physics.forward()
        self._steps += 1
        info = {"steps": self._steps, "truncated": self._steps >= self.spec.max_steps}
        return StepResult(reward=reward, terminated=False, info=info)

    # -- observations ------------------------------------------------------------
    def render(self) -> np.ndarray:
        s = self.spec.image_size
        frame = self.physics.render(height=s, width=s, camera_id=0)
        return np.ascontiguousarray(frame, dtype=np.uint8)

    def proprio(self) -> np.ndarray:
        env = self._require_env()
        obs = env.task.get_observation(env.physics)
        vec = np.concatenate([np.asarray(obs[k], dtype=np.float64).ravel() for k in sorted(obs)])
        return vec.astype(np.float32)

    def get_state(self) -> np.ndarray:
        """``[qpos, qvel, act, ctrl, task extras]``: ``physics.get_state()`` plus the last
        control (contact forces, hence hopper's touch sensors, depend on it) plus model-side
        episode variables (reacher's target)."""
        physics = self.physics
        parts = [physics.get_state(), physics.data.ctrl, self._extra_state()]
        return np.concatenate(parts).astype(np.float64)

    def set_state(self, state: np.ndarray) -> None:
        state = np.asarray(state, dtype=np.float64).reshape(-1)
        if state.shape != (self.spec.state_dim,):
            raise ValueError(
                f"{self.spec.name}: state must have shape ({self.spec.state_dim},), got "
                f"{state.shape}; pass an array returned by get_state()"
            )
        physics = self.physics
        n, nu = physics.get_state().size, physics.model.nu
        physics.set_state(state[:n])
        physics.data.ctrl[:] = state[n : n + nu]
        self._set_extra_state(state[n + nu :])
        physics.forward()  # recompute positions, contacts and sensors of the new state

    def _extra_state(self) -> np.ndarray:
        """Model-side episode variables outside ``physics.get_state`` (reacher target)."""
        return np.zeros(0)

    def _set_extra_state(self, extra: np.ndarray) -> None:
        pass

    def _root_group(self) -> np.ndarray:
        """Torso world position (x, z) and centre-of-mass velocity (vx, vz)."""
        named = self.physics.named.data
        pos = named.xpos["torso"][[0, 2]]
        vel = named.subtree_linvel["torso"][[0, 2]]
        return np.concatenate([pos, vel]).astype(np.float32)

    # -- evaluation protocol -------------------------------------------------------
    def qpos_distance(self, goal: np.ndarray) -> float:
        """L2 distance between the current qpos and the goal state's qpos.

        Differences of unlimited hinge joints (reacher shoulder, cheetah/hopper pitch)
        are wrapped to ``[-pi, pi]`` so that one full turn counts as the same pose.
        """
        goal = np.asarray(goal, dtype=np.float64).reshape(-1)
        if goal.shape != (self.spec.state_dim,):
            raise ValueError(
                f"{self.spec.name}: goal must have shape ({self.spec.state_dim},), got "
                f"{goal.shape}; pass a state from sample_goal() or get_state()"
            )
        qpos = self.physics.data.qpos
        diff = qpos - goal[: qpos.size]
        diff[self._wrap] = (diff[self._wrap] + np.pi) % (2 * np.pi) - np.pi
        return float(np.linalg.norm(diff))

    def sample_goal(self, rng: np.random.Generator) -> np.ndarray:
        """Roll ``goal_steps`` uniform random actions from the current state and return
        the state reached; the current state is then restored exactly (including the
        solver warm start), so the episode continues as if nothing happened.

        Rolling out from the current state (DINO-WM's Push-T protocol: the state some
        steps along a trajectory) keeps the goal reachable and keeps the episode's
        non-controllable variables, such as reacher's target, unchanged.
        """
        physics = self.physics
        model, data = physics.model.ptr, physics.data.ptr
        backup = mujoco.MjData(model)
        mujoco.mj_copyData(backup, model, data)
        extra, steps = self._extra_state(), self._steps
        try:
            for _ in range(self.goal_steps):
                self.step(rng.uniform(-1.0, 1.0, self.spec.action_dim))
            goal = self.get_state()
        finally:
            mujoco.mj_copyData(data, model, backup)
            self._set_extra_state(extra)
            self._steps = steps
        return goal

    def is_success(self, goal: np.ndarray | None = None) -> bool:
        """Goal reaching: qpos L2 distance to ``goal`` below ``spec.success_threshold``.

        Raises:
            ValueError: if ``goal`` is None and the task has no intrinsic success test.
        """
        if goal is None:
            raise ValueError(
                f"{self.spec.name} has no intrinsic success test; pass a goal state from "
                "sample_goal(), or evaluate by episode return"
            )
        return self.qpos_distance(goal) < float(self.spec.success_threshold)

    def close(self) -> None:
        if self._env is not None:
            self._env.close()
            self._env = None


class ReacherTask(DMCTask):
    """reacher-easy: a 2-link arm touching a randomly placed target (radius 0.05).

    State = qpos (2) + qvel (2) + ctrl (2) + target (x, y) (2); the target lives in the model.
    ``is_success(None)`` is dm-control's own criterion: finger within target radius.
    """

    domain, dmc_task = "reacher", "easy"
    spec = _dmc_spec("reacher", 2, {"position": 2, "to_target": 2, "velocity": 2}, 8, "fixed", "dm_control.suite reacher-easy")

    def _extra_state(self) -> np.ndarray:
        return self.physics.named.model.geom_pos["target", :2].copy()

    def _set_extra_state(self, extra: np.ndarray) -> None:
        self.physics.named.model.geom_pos["target", :2] = extra

    def finger_in_target(self) -> bool:
        """dm-control's success: finger-target distance within the summed radii."""
        physics = self.physics
        radii = physics.named.model.geom_size[["target", "finger"], 0].sum()
        return bool(physics.finger_to_target_dist() <= radii)

    def probe_groups(self) -> dict[str, np.ndarray]:
        target = self.physics.named.data.geom_xpos["target", :2]
        return {"proprio": self.proprio(), "goal": np.asarray(target, dtype=np.float32)}

    def is_success(self, goal: np.ndarray | None = None) -> bool:
        if goal is None:
            return self.finger_in_target()
        return super().is_success(goal)


class CheetahTask(DMCTask):
    """cheetah-run: a planar 6-actuator runner rewarded for forward speed.

    State = qpos (9) + qvel (9) + ctrl (6). Probe group ``object``: torso x, z and com vx, vz
    (the root x position is not in proprio).
    """

    domain, dmc_task = "cheetah", "run"
    spec = _dmc_spec("cheetah", 6, {"position": 8, "velocity": 9}, 24, "side", "dm_control.suite cheetah-run")

    def probe_groups(self) -> dict[str, np.ndarray]:
        return {"proprio": self.proprio(), "object": self._root_group()}


class HopperTask(DMCTask):
    """hopper-hop: a planar one-legged hopper rewarded for standing and hopping forward.

    State = qpos (7) + qvel (7) + ctrl (4). Probe group ``object``: torso x, z and com vx, vz.
    """

    domain, dmc_task = "hopper", "hop"
    spec = _dmc_spec("hopper", 4, {"position": 6, "touch": 2, "velocity": 7}, 18, "cam0", "dm_control.suite hopper-hop")

    def probe_groups(self) -> dict[str, np.ndarray]:
        return {"proprio": self.proprio(), "object": self._root_group()}
