"""PointMaze: a force-actuated ball in gymnasium-robotics' U-maze (``PointMaze_UMaze-v3``).

The MuJoCo model has no top-down camera, so frames come from one explicit free camera
looking straight down at the maze centre (:data:`CAMERA`), rendered with our own
``mujoco.Renderer`` (shadows and reflections off). The env's red goal marker is made
fully transparent, so frames show only the maze and the ball (the green agent site).
With azimuth 90 the image is upright: +x to the right, +y up.

* action: 2-D force in ``[-1, 1]``, mapped linearly to the env's actuator range;
* proprio = state = ``(x, y, vx, vy)`` of the ball (MuJoCo ``qpos`` and ``qvel``);
* success: ``||xy - goal_xy|| < 0.5`` (DINO-WM; the env itself uses 0.45);
* ``substeps``: MuJoCo steps per task step. gymnasium-robotics' maze steps once (0.01 s);
  DINO-WM's maze (D4RL's ``maze_model`` with ``frame_skip=5``) five times, so at the same
  dataset frameskip and goal_H one of its plans spans 5x the physical time and distance.

Example:
    >>> task = PointMazeTask(image_size=64)
    >>> task.reset(seed=0)
    >>> task.render().shape
    (64, 64, 3)
    >>> task.close()
"""

from __future__ import annotations

import contextlib
import io
import logging
import atexit
import os
import weakref
from dataclasses import replace
from typing import Any

import numpy as np

from tcwm_gym.tasks.base import StepResult, Task, TaskSpec

__all__ = ["PointMazeTask", "CAMERA"]

logger = logging.getLogger(__name__)

CAMERA: dict[str, Any] = {
    "type": "free",
    "lookat": (0.0, 0.0, 0.0),
    "distance": 5.0,
    "elevation": -90.0,
    "azimuth": 90.0,
}
"""The fixed top-down camera: at 45 deg fovy it sees about [-2.07, 2.07]^2 on the floor,
the whole 3x3 free area of the U-maze plus most of the outer walls."""

SUCCESS_DISTANCE = 0.5
GOAL_NOISE = 0.25
"""Half-width of the uniform noise around a cell centre, as the env uses for resets."""


_LIVE: "weakref.WeakSet[PointMazeTask]" = weakref.WeakSet()
_EXIT_HOOK: list[bool] = []


def _track(task: "PointMazeTask") -> None:
    """Close live tasks at exit, before MuJoCo's own exit hook terminates EGL.

    Registered after the first renderer exists (hence after ``mujoco.egl`` registered its
    hook), so it runs first; otherwise unclosed renderers print EGL errors at exit.
    """
    _LIVE.add(task)
    if not _EXIT_HOOK:
        atexit.register(lambda: [t.close() for t in list(_LIVE)])
        _EXIT_HOOK.append(True)


class PointMazeTask(Task):
    """PointMaze U-maze with a fixed top-down camera and no goal marker.

    Args:
        image_size: side length of the rendered square frame in pixels.
        substeps: MuJoCo steps per task step, each with the same force after one velocity clip
            (1: gymnasium-robotics' maze; 5: DINO-WM's). Data, models and plans must agree on it.
    """

    spec = TaskSpec(
        name="pointmaze",
        family="navigation",
        action_dim=2,
        proprio_dim=4,
        proprio_names=("x", "y", "vx", "vy"),
        state_dim=4,
        image_size=128,
        camera="topdown_free(lookat=(0,0,0), distance=5.0, elevation=-90, azimuth=90)",
        render_settings={
            **{f"camera_{k}": list(v) if isinstance(v, tuple) else v for k, v in CAMERA.items()},
            "shadows": False,
            "reflections": False,
            "goal_marker": False,
        },
        max_steps=100,
        default_policy="random",
        recipe="uniform random forces (held a few steps) from the env's random start cell",
        success_threshold=SUCCESS_DISTANCE,
        source="gymnasium-robotics PointMaze_UMaze-v3",
    )

    def __init__(self, image_size: int = 128, substeps: int = 1) -> None:
        if image_size < 16:
            raise ValueError(f"image_size must be >= 16, got {image_size}")
        if int(substeps) != substeps or substeps < 1:
            raise ValueError(f"pointmaze: substeps must be an integer >= 1 (1 = gymnasium-robotics, "
                             f"5 = DINO-WM's maze), got {substeps}")
        self.substeps = int(substeps)
        source = type(self).spec.source + ("" if self.substeps == 1 else f", {self.substeps} MuJoCo steps per env step")
        self.spec = replace(type(self).spec, image_size=image_size, source=source)
        self._env: Any = None  # PointMazeEnv, built on first use
        self._renderer: Any = None
        self._camera: Any = None
        self._goal: np.ndarray | None = None

    # -- simulator ---------------------------------------------------------
    def _ensure_env(self) -> Any:
        if self._env is not None:
            return self._env
        if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
            os.environ["MUJOCO_GL"] = "egl"  # headless default; must precede importing mujoco
        import gymnasium as gym
        import mujoco

        with contextlib.redirect_stderr(io.StringIO()):  # silence a version notice on import
            import gymnasium_robotics
        gym.register_envs(gymnasium_robotics)
        env = gym.make("PointMaze_UMaze-v3", continuing_task=True, reset_target=False).unwrapped
        # PointEnv.step clips the velocity once, then runs do_simulation(action, frame_skip): with
        # frame_skip = substeps that is exactly DINO-WM's maze step (clip_velocity, then 5 MuJoCo steps).
        env.point_env.frame_skip = self.substeps
        with contextlib.suppress(OSError):  # the env leaves its generated XML in /tmp
            os.remove(env.tmp_xml_file_path)
        model = env.point_env.model
        model.site_rgba[env.target_site_id, 3] = 0.0  # hide the goal marker
        n = self.spec.image_size
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, n)
        model.vis.global_.offheight = max(model.vis.global_.offheight, n)
        self._renderer = mujoco.Renderer(model, height=n, width=n)
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = CAMERA["lookat"]
        cam.distance = CAMERA["distance"]
        cam.elevation = CAMERA["elevation"]
        cam.azimuth = CAMERA["azimuth"]
        self._camera = cam
        self._scene_option = mujoco.MjvOption()
        self._env = env
        _track(self)
        logger.debug("built PointMaze_UMaze-v3 with a %d px top-down renderer", n)
        return env

    def _require_reset(self) -> Any:
        if self._env is None:
            raise RuntimeError("pointmaze: call reset() before using the task")
        return self._env

    # -- episode control ---------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        env = self._ensure_env()
        env.reset(seed=seed)

    def step(self, action: np.ndarray) -> StepResult:
        env = self._require_reset()
        a = self.check_action(action)
        low, high = env.action_space.low, env.action_space.high
        env.step((low + (a + 1.0) * 0.5 * (high - low)).astype(np.float64))
        reward = 0.0
        if self._goal is not None:
            reward = float(self.is_success(self._goal))
        return StepResult(reward=reward)

    # -- observations ------------------------------------------------------
    def render(self) -> np.ndarray:
        env = self._require_reset()
        self._renderer.update_scene(
            env.point_env.data, camera=self._camera, scene_option=self._scene_option
        )
        return self._renderer.render()

    def proprio(self) -> np.ndarray:
        return self.get_state().astype(np.float32)

    def get_state(self) -> np.ndarray:
        data = self._require_reset().point_env.data
        return np.concatenate([data.qpos, data.qvel]).astype(np.float64)

    def set_state(self, state: np.ndarray) -> None:
        env = self._require_reset()
        s = np.asarray(state, dtype=np.float64).reshape(-1)
        if s.shape != (4,):
            raise ValueError(
                f"pointmaze: state must have shape (4,) = (x, y, vx, vy), got {np.shape(state)}"
            )
        env.point_env.set_state(s[:2], s[2:])

    def probe_groups(self) -> dict[str, np.ndarray]:
        goal = np.zeros(2) if self._goal is None else self._goal[:2]
        return {"proprio": self.proprio(), "goal": goal.astype(np.float32)}

    # -- evaluation protocol -------------------------------------------------
    def free_cells(self) -> list[tuple[int, int]]:
        """The (row, col) indices of the maze's free cells."""
        maze = self._ensure_env().maze
        return [(i, j) for i, row in enumerate(maze.maze_map) for j, c in enumerate(row) if c != 1]

    def cell_of(self, xy: np.ndarray) -> tuple[int, int]:
        """The (row, col) maze cell containing the point ``xy``."""
        i, j = self._ensure_env().maze.cell_xy_to_rowcol(np.asarray(xy, dtype=np.float64))
        return int(i), int(j)

    def is_free(self, xy: np.ndarray) -> bool:
        """Whether ``xy`` lies in a free (non-wall) cell of the maze."""
        maze = self._ensure_env().maze
        i, j = self.cell_of(xy)
        return 0 <= i < maze.map_length and 0 <= j < maze.map_width and maze.maze_map[i][j] != 1

    def set_goal(self, goal: np.ndarray | None) -> None:
        """Make ``goal`` the active goal (reward, ``probe_groups()["goal"]``, ``is_success()``)."""
        if goal is None:
            self._goal = None
            return
        self._goal = self._check_goal(goal)
        env = self._ensure_env()
        env.goal = self._goal[:2].copy()  # keep the env's own (hidden) goal in sync
        env.update_target_site_pos()

    def sample_goal(self, rng: np.random.Generator) -> np.ndarray:
        """A goal state uniform over free cells: cell centre + U(-0.25, 0.25) noise, zero velocity.

        Does not change the task; pass the result to :meth:`set_goal` to activate it.
        """
        cells = self.free_cells()
        i, j = cells[int(rng.integers(len(cells)))]
        centre = self._env.maze.cell_rowcol_to_xy(np.array([i, j]))
        xy = centre + rng.uniform(-GOAL_NOISE, GOAL_NOISE, 2)
        return np.concatenate([xy, np.zeros(2)])

    def is_success(self, goal: np.ndarray | None = None) -> bool:
        if goal is None:
            if self._goal is None:
                raise ValueError(
                    "pointmaze: is_success needs a goal; pass one or call set_goal() first"
                )
            goal = self._goal
        g = self._check_goal(goal)
        return bool(np.linalg.norm(self.get_state()[:2] - g[:2]) < SUCCESS_DISTANCE)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._env is not None:
            self._env.close()
            self._env = None
        _LIVE.discard(self)

    @staticmethod
    def _check_goal(goal: np.ndarray) -> np.ndarray:
        g = np.asarray(goal, dtype=np.float64).reshape(-1)
        if g.shape not in ((2,), (4,)):
            raise ValueError(
                f"pointmaze: goal must be a state (4,) or an xy (2,), got {np.shape(goal)}"
            )
        return g
