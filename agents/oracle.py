"""The oracle planner: the same CEM, with the simulator itself as the model.

``tcwm plan --planner oracle`` runs :class:`OracleAgent`: the CEM optimiser, sampling
space, warm start, budget and protocol of ``--planner cem``, but every candidate is scored
by rolling it out in the real simulator from the current state (``task.get_state`` /
``task.set_state``) and measuring the true-state distance of the last state to the goal
state (:func:`goal_distance`). It bounds what the planner can do: where the oracle
succeeds and the world-model planner fails, the model is the reason; where both fail, the
planner (or its budget) is.

The rollouts use the task's own ``set_state``, which restores everything the tasks define
as state (Wall, PointMaze, DMC exactly; Push-T its bodies' poses and velocities, not the
physics engine's contact cache), and the state is restored after each candidate, so the
episode continues exactly where it was. Candidates advance with ``task.simulate``, the
task's step without its reward and info (on Push-T it skips the goal-zone coverage, about
40 % of a step), so the states reached are exactly ``step``'s.

Example:
    >>> agent = OracleAgent(wm, CEMConfig(samples=100, iterations=5), env)   # doctest: +SKIP
    >>> actions = agent.env_actions()                                         # doctest: +SKIP
"""

from __future__ import annotations

import contextlib
from typing import Any, Iterator

import numpy as np
import torch
from torch import Tensor

from agents.cem import CEMAgent, CEMConfig, CostFn, StopFn
from agents.common import split_frameskip

__all__ = ["OracleAgent", "goal_distance", "simulator_goal_cost", "restored_state", "replay"]


def goal_distance(task: Any, goal: np.ndarray) -> float:
    """True-state distance of the task's current state to ``goal``, in units of the success threshold.

    ``< 1`` where the task's success test passes (the sum of the two ratios for Push-T,
    whose test has two thresholds), so costs compare across tasks:

    * Wall, PointMaze: L2 of the (x, y) positions / 4.5 resp. 0.5;
    * Push-T: L2 of (agent, block) positions / 20 + block angle difference / (pi / 9);
    * dm-control: qpos L2 (angles wrapped) / 0.15.

    Raises:
        ValueError: for a task without a goal-state distance (robosuite: intrinsic success only).
    """
    name = task.spec.name
    g = np.asarray(goal, dtype=np.float64).reshape(-1)
    if name in ("wall", "pointmaze"):
        return float(np.linalg.norm(task.get_state()[:2] - g[:2]) / task.spec.success_threshold)
    if name == "pusht":
        from tcwm_gym.tasks.pusht import SUCCESS_ANGLE, SUCCESS_POSITION, angle_diff

        s = task.get_state()
        return float(np.linalg.norm(s[:4] - g[:4]) / SUCCESS_POSITION + angle_diff(s[4], g[4]) / SUCCESS_ANGLE)
    if hasattr(task, "qpos_distance"):
        return float(task.qpos_distance(g) / task.spec.success_threshold)
    raise ValueError(f"{name} has no goal-state distance for the oracle (its success test is intrinsic); "
                     "use --planner cem or ldp on it")


@contextlib.contextmanager
def restored_state(task: Any) -> Iterator[np.ndarray]:
    """Run the block from the task's current state and put that state back afterwards."""
    state = task.get_state()
    try:
        yield state
    finally:
        task.set_state(state)


def replay(task: Any, env_actions: np.ndarray) -> None:
    """Step the task through ``env_actions (T, A)`` (no rendering, no env bookkeeping: ``task.simulate``)."""
    for a in env_actions:
        task.simulate(a)


def simulator_goal_cost(task: Any, goal: np.ndarray, frameskip: int) -> CostFn:
    """CEM cost from the simulator: each candidate ``(K, fs * A)`` rolled out from the current state.

    Returns:
        A cost function raw actions ``(N, K, fs * A)`` -> :func:`goal_distance` of each
        candidate's last state ``(N,)``; the task's state is unchanged afterwards.
    """
    goal = np.asarray(goal, dtype=np.float64)
    goal_distance(task, goal)  # an unsupported task fails here, before any rollout

    def cost(actions: Tensor) -> Tensor:
        a = actions.detach().cpu().numpy()
        out = np.empty(a.shape[0], dtype=np.float64)
        with restored_state(task) as start:
            for i, cand in enumerate(a):
                task.set_state(start)
                replay(task, split_frameskip(cand, frameskip))
                out[i] = goal_distance(task, goal)
        return torch.as_tensor(out, dtype=torch.float32, device=actions.device)

    return cost


class OracleAgent(CEMAgent):
    """CEM-MPC whose model is the simulator (see the module docstring).

    Args:
        wm: the world model whose action normalisation defines the sampling space, so the
            oracle searches the same space as ``--planner cem`` on that model.
        config: CEM and MPC settings (``alpha_proprio`` is unused: the cost is the true state's).
        env: the :class:`~tcwm_gym.envs.planning_env.TCWMPlanningEnv` being evaluated; its
            ``task`` is rolled out and its ``goal_state`` is the target.
    """

    def __init__(self, wm: Any, config: CEMConfig, env: Any) -> None:
        super().__init__(wm, config)
        self.env = env

    def act(self, *_: Any, stop: StopFn | None = None, **__: Any) -> np.ndarray:
        """Replan from the simulator's current state; ``(execute, fs * A)`` model-step actions.

        Raises:
            ValueError: the episode's goal is an image, not a state.
        """
        goal = self.env.goal_state
        if goal is None:
            raise ValueError("the oracle needs a goal state; reset the env with a sampled, dataset or goal_state goal")
        cost = simulator_goal_cost(self.env.task, goal, self.wm.frameskip)
        return self._receding(lambda init: self.optimize(cost, init_mean=init, stop=stop))

    def env_actions(self, *_: Any, stop: StopFn | None = None, **__: Any) -> np.ndarray:
        """:meth:`act` split into env steps ``(execute * frameskip, action_dim)``; latents are ignored."""
        return split_frameskip(self.act(stop=stop), self.wm.frameskip)
