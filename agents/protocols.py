"""The two named goal-reaching protocols of ``tcwm plan --protocol``: ``dinowm`` and ``strict``.

``dinowm`` is DINO-WM's evaluation (its ``plan_*.yaml``, ``planning/mpc.py``, ``planning/cem.py``;
``shared/DESIGN.md`` §5), the only protocol whose numbers sit next to the published anchors:

* goals: ``--goal-source dataset`` takes the two ends of a held-out trajectory segment of
  ``frameskip * goal_h + 1`` env steps (DINO-WM's ``dset``; the start is the segment's first
  state), ``--goal-source random`` the task's own start/goal sampler (DINO-WM's
  ``random_state``: Wall the other room, PointMaze any free cell). Default per task as in
  DINO-WM's configs: ``random`` for Wall and PointMaze, ``dataset`` elsewhere (Push-T).
  DINO-WM's own samplers differ from the tasks' in two details, each an option of its own
  (:func:`episode_options`): its maze starts move (``--start-velocity dinowm``) and its Wall
  starts and goals keep 2 dot std clear of the walls and borders (``--sampler dinowm``);
* planner: horizon = ``goal_h`` = 5, CEM 300 samples x 10 iterations (30 for Push-T), top 30,
  sigma_0 = 1 data std, no std floor, alpha_proprio 1 on Wall and Push-T and 0 elsewhere;
* MPC: the whole plan is executed (``execute = horizon``), success is tested on the state
  reached at the end of each executed plan, and it replans until success, here capped at
  ``max_replans`` (default 50) plans (DINO-WM's ``max_iter: null`` never stops);
* **simulator feedback**: after every CEM iteration the current mean plan is replayed in
  the real simulator from the current state (``get_state`` / ``set_state``) and the search
  stops as soon as that replay reaches the goal (DINO-WM's ``eval_every: 1``). Output rows
  carry ``sim_feedback`` and the number of such checks; turn it off with
  ``--no-sim-feedback`` to measure the model alone under otherwise DINO-WM settings.

``strict`` uses no simulator feedback besides executing actions: the task's hard goals
(Wall: the other room, through the door; PointMaze: any free cell; Push-T: 25 steps of
scripted pushing; DMC: a reached pose; robosuite: a success state), redrawn while the start
already satisfies them; success at any executed env step; a step budget per episode
(``--max-steps``, default the task's episode length) and ``max_replans``; CEM settings as
given (defaults 300 x 10, top 30, horizon 5, execute 5, std floor 0.05 data std).

The success tests are the tasks' own ``is_success(goal)``, which are DINO-WM's: Wall L2 <
4.5, PointMaze L2 < 0.5, Push-T position L2 < 20 and angle < pi/9, DMC qpos L2 < 0.15.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Literal

import numpy as np

from agents.common import split_frameskip, stream_seed
from agents.oracle import replay, restored_state

__all__ = ["Protocol", "GoalSource", "ProtocolSettings", "resolve_protocol", "DatasetSegments", "held_out_episodes",
           "SimulatorCheck", "DINOWM", "STRICT", "GOAL_H", "DINOWM_MAZE_VELOCITY", "episode_options",
           "dinowm_wall_options"]

Protocol = Literal["strict", "dinowm"]
GoalSource = Literal["random", "dataset"]

GOAL_H = 5
"""DINO-WM's goal_H: model steps between a dataset segment's start and goal, and the horizon."""
DINOWM = {"samples": 300, "topk": 30, "iterations": 10, "max_replans": 50, "min_std": 0.0}
"""DINO-WM's CEM / MPC settings shared by all tasks (the replanning cap is ours)."""
DINOWM_ITERATIONS = {"pusht": 30}
DINOWM_ALPHA = {"wall": 1.0, "pusht": 1.0}
DINOWM_GOAL_SOURCE: dict[str, GoalSource] = {"wall": "random", "pointmaze": "random"}
DINOWM_MAZE_VELOCITY = 5.2262554
"""Bound of the uniform start velocity per axis of DINO-WM's maze sampler (its ``STATE_RANGES``)."""
STRICT = {"horizon": 5, "samples": 300, "topk": 30, "iterations": 10, "execute": 5, "alpha_proprio": 0.0,
          "max_replans": 50, "min_std": 0.05}
_SEGMENT_STREAM = 0x5345474D  # "SEGM": the dataset segment draw's own seed stream
_VELOCITY_STREAM = 0x56454C4F  # "VELO": the start velocities' own seed stream
_SAMPLER_STREAM = 0x53414D50  # "SAMP": DINO-WM's Wall start/goal draws


@dataclass(frozen=True)
class ProtocolSettings:
    """The settings one evaluation runs with, after the protocol filled what the options left open."""

    protocol: Protocol
    """Name of the protocol."""
    goal_source: GoalSource
    """Where starts and goals come from."""
    horizon: int
    """CEM horizon (model steps)."""
    samples: int
    """CEM samples per iteration."""
    topk: int
    """CEM elites."""
    iterations: int
    """CEM iterations per plan."""
    execute: int
    """Model steps executed per plan."""
    min_std: float
    """Floor of the CEM std (data stds)."""
    alpha_proprio: float
    """Weight of the proprio cost term."""
    max_replans: int
    """Plans per episode at most."""
    max_steps: int
    """Env steps per episode at most."""
    sim_feedback: bool
    """Whether CEM replays its mean plan in the simulator after each iteration (DINO-WM's check)."""
    success_at_plan_end: bool
    """Test success at the end of each executed plan (dinowm) instead of at every env step (strict)."""
    deviations: tuple[str, ...] = ()
    """dinowm settings that differ from DINO-WM's, e.g. a CPU-feasible sample count."""


def resolve_protocol(cfg: Any, task: str, frameskip: int, episode_steps: int) -> ProtocolSettings:
    """Fill the options a :class:`~agents.plan_eval.PlanEvalConfig` left ``None`` from its protocol.

    Args:
        cfg: the plan options (``protocol``, ``goal_source``, ``horizon``, ... ``None`` = default).
        task: task id (per-task DINO-WM settings).
        frameskip: env steps per model step.
        episode_steps: the task's episode length (strict's default step budget).

    Raises:
        ValueError: an option the protocol does not allow (strict with simulator feedback or
            dataset goals) or an unknown protocol.
    """
    given = {k: getattr(cfg, k) for k in ("horizon", "samples", "topk", "iterations", "execute", "alpha_proprio",
                                          "max_replans") if getattr(cfg, k) is not None}
    if cfg.protocol == "strict":
        if cfg.sim_feedback:
            raise ValueError("the strict protocol has no simulator feedback; "
                             "drop --sim-feedback or use --protocol dinowm")
        if cfg.goal_source not in (None, "random"):
            raise ValueError("the strict protocol uses the task's hard goals; "
                             "drop --goal-source or use --protocol dinowm")
        s = {**STRICT, **given}
        return ProtocolSettings("strict", "random", s["horizon"], s["samples"], s["topk"], s["iterations"],
                                s["execute"], s["min_std"], s["alpha_proprio"], s["max_replans"],
                                int(cfg.max_steps or episode_steps), sim_feedback=False, success_at_plan_end=False)
    if cfg.protocol != "dinowm":
        raise ValueError(f"protocol {cfg.protocol!r} is unknown; use 'strict' or 'dinowm'")
    ref = {**DINOWM, "horizon": cfg.goal_h, "execute": cfg.goal_h, "iterations": DINOWM_ITERATIONS.get(task, 10),
           "alpha_proprio": DINOWM_ALPHA.get(task, 0.0)}
    s = {**ref, **given}
    source = cfg.goal_source or DINOWM_GOAL_SOURCE.get(task, "dataset")
    sim = True if cfg.sim_feedback is None else bool(cfg.sim_feedback)
    # The replanning cap is ours (DINO-WM replans forever), so changing it is no deviation.
    deviations = [f"{k}={s[k]} (DINO-WM {ref[k]})" for k in sorted(given) if s[k] != ref[k] and k != "max_replans"]
    if cfg.goal_h != GOAL_H:
        deviations.append(f"goal_h={cfg.goal_h} (DINO-WM {GOAL_H})")
    if not sim:
        deviations.append("no simulator feedback (DINO-WM checks the mean plan in the simulator)")
    # The step budget never binds before the replanning cap: DINO-WM has no step limit.
    budget = int(cfg.max_steps or s["max_replans"] * s["execute"] * frameskip)
    return ProtocolSettings("dinowm", source, s["horizon"], s["samples"], s["topk"], s["iterations"], s["execute"],
                            s["min_std"], s["alpha_proprio"], s["max_replans"], budget, sim_feedback=sim,
                            success_at_plan_end=True, deviations=tuple(deviations))


class DatasetSegments:
    """DINO-WM's ``dset`` goals: start and goal states at the two ends of a held-out segment.

    Episode ``seed`` draws (from its own stream) one eligible held-out episode and an offset
    ``t`` uniformly; the start is ``states[t]``, the goal ``states[t + frameskip * goal_h]``.

    Args:
        path: the dataset.
        episodes: positions of the held-out episodes (``None``: all of them).
        length: env steps of a segment, ``frameskip * goal_h + 1``.
        task: the task the dataset must hold.

    Raises:
        FileNotFoundError / ValueError: a missing dataset, another task, or no episode long enough.
    """

    def __init__(self, path: str | Path, episodes: Any, length: int, task: str) -> None:
        from tcwm_gym.data.dataset import OfflineDataset

        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"dataset {path} for --goal-source dataset is missing; pass --dataset PATH "
                                    "(the checkpoint's training dataset) or use --goal-source random")
        self.length = int(length)
        with OfflineDataset(path) as ds:
            if ds.task != task:
                raise ValueError(f"dataset {path} holds task {ds.task!r}, not the model's {task!r}; "
                                 "pass its own --dataset")
            idx = range(len(ds)) if episodes is None else [int(i) for i in episodes]
            self.states = [np.asarray(ds.episode(i, keys=("states",))["states"], np.float64) for i in idx
                           if ds.lengths[i] >= self.length]
        if not self.states:
            raise ValueError(f"no held-out episode of {path} has the {self.length} steps a segment needs; "
                             "lower --goal-h or collect longer episodes")

    def options(self, seed: int) -> dict[str, np.ndarray]:
        """``reset`` options ``{"start_state", "goal_state"}`` of the episode with this seed."""
        rng = np.random.default_rng(stream_seed(seed, _SEGMENT_STREAM))
        states = self.states[int(rng.integers(len(self.states)))]
        t = int(rng.integers(len(states) - self.length + 1))
        return {"start_state": states[t].copy(), "goal_state": states[t + self.length - 1].copy()}


def held_out_episodes(header: dict[str, Any], dataset: str | None) -> tuple[str, list[int] | None]:
    """``(path, episodes)`` of the dataset goals: the checkpoint's training dataset and its
    validation episodes, or all episodes of another ``dataset`` (none of it was trained on)."""
    train = header.get("train", {})
    trained_on = train.get("dataset")
    if dataset is None:
        if not trained_on:
            raise ValueError("the checkpoint does not name its training dataset; pass --dataset PATH")
        return str(trained_on), list(train.get("val_episodes", [])) or None
    same = bool(trained_on) and Path(trained_on).exists() and Path(dataset).exists() and \
        Path(trained_on).samefile(dataset)
    return str(dataset), (list(train.get("val_episodes", [])) or None) if same else None


class SimulatorCheck:
    """DINO-WM's in-optimiser success check, as a CEM ``stop`` callback: **simulator feedback**.

    Replays the current mean plan (all ``horizon`` model steps, as DINO-WM does) in the
    env's simulator from the current state and reports whether the state reached passes the
    success test; the simulator is put back to where it was. ``calls`` counts the replays.

    Args:
        env: the :class:`~tcwm_gym.envs.planning_env.TCWMPlanningEnv` being evaluated.
        frameskip: env steps per model step.
    """

    def __init__(self, env: Any, frameskip: int) -> None:
        self.env, self.frameskip, self.calls = env, int(frameskip), 0

    def __call__(self, mean: Any) -> bool:
        goal = self.env.goal_state
        if goal is None:
            raise ValueError("simulator feedback needs a goal state, not a goal image; use --no-sim-feedback")
        self.calls += 1
        with restored_state(self.env.task):
            replay(self.env.task, split_frameskip(mean, self.frameskip))
            return bool(self.env.task.is_success(goal))


def episode_options(cfg: Any, st: ProtocolSettings, wm: Any) -> Callable[[int], dict[str, Any]]:
    """``seed -> reset options`` of the plan's episodes: dataset segments, the task's own sampler (``{}``,
    or a DINO-WM start velocity on PointMaze), or DINO-WM's Wall sampler (a start and a goal state).

    Args:
        cfg: the plan options (``sampler``, ``start_velocity``, ``dataset``, ``goal_h``).
        st: the resolved protocol (its goal source).
        wm: the world model (``task``, ``header``, ``frameskip``).

    Raises:
        ValueError: ``--start-velocity dinowm`` off PointMaze, ``--sampler dinowm`` off Wall, either with
            dataset segments (their starts are the recorded states), or both at once.
    """
    if cfg.sampler != "task" and cfg.start_velocity != "rest":
        raise ValueError("--sampler and --start-velocity draw starts for different tasks (Wall, PointMaze); "
                         "pass one of them")
    if cfg.sampler != "task":
        if wm.task != "wall" or st.goal_source != "random":
            raise ValueError(f"--sampler {cfg.sampler} is for Wall starts and goals from the task's sampler "
                             f"(goal source random); got {wm.task} with goal source {st.goal_source}")
        return dinowm_wall_options
    if cfg.start_velocity != "rest":
        if wm.task != "pointmaze" or st.goal_source != "random":
            raise ValueError(f"--start-velocity {cfg.start_velocity} is for PointMaze starts from the task's sampler "
                             f"(goal source random); got {wm.task} with goal source {st.goal_source}")
        return lambda seed: {"start_velocity": np.random.default_rng(stream_seed(seed, _VELOCITY_STREAM)).uniform(
            -DINOWM_MAZE_VELOCITY, DINOWM_MAZE_VELOCITY, 2)}
    if st.goal_source == "random":
        return lambda seed: {}
    path, episodes = held_out_episodes(wm.header, cfg.dataset)
    segments = DatasetSegments(path, episodes, wm.frameskip * cfg.goal_h + 1, wm.task)
    return segments.options


def dinowm_wall_options(seed: int) -> dict[str, np.ndarray]:
    """``reset`` options ``{"start_state", "goal_state"}`` of DINO-WM's Wall sampler for this episode seed
    (its ``sample_random_init_goal_states``: opposite rooms, :data:`~tcwm_gym.tasks.wall.DINOWM_MARGIN`
    clear of every wall and border), drawn from its own seed stream."""
    from tcwm_gym.tasks.wall import DINOWM_MARGIN, WallTask

    start, goal = WallTask.sample_start_goal(np.random.default_rng(stream_seed(seed, _SAMPLER_STREAM)),
                                             margin=DINOWM_MARGIN)
    return {"start_state": start, "goal_state": goal}
