"""The oracle planner: CEM with the real Wall simulator as its model and the true-state cost."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from agents.cem import CEMConfig
from agents.oracle import OracleAgent, goal_distance, replay, restored_state, simulator_goal_cost
from agents.plan_eval import PlanEvalConfig, _episode
from agents.protocols import resolve_protocol
from tcwm_gym.envs.planning_env import TCWMPlanningEnv
from tcwm_gym.tasks.wall import WallTask
from tcwm_gym.world_model import load_world_model

START, GOAL = np.array([10.0, 40.0, 0.0, 0.0]), np.array([24.0, 40.0, 0.0, 0.0])  # same room, 14 apart


def _task(state=START) -> WallTask:
    task = WallTask(image_size=16)
    task.reset(seed=0)
    task.set_state(state)
    return task


def test_goal_distance_is_in_units_of_the_success_threshold():
    task = _task()
    assert goal_distance(task, GOAL) == pytest.approx(14.0 / 4.5)
    task.set_state(GOAL + [4.4, 0, 0, 0])
    assert goal_distance(task, GOAL) < 1.0 and task.is_success(GOAL)
    with pytest.raises(ValueError, match="--planner cem or ldp"):
        goal_distance(SimpleNamespace(spec=SimpleNamespace(name="lift")), GOAL)


def test_simulator_cost_rolls_each_candidate_out_from_the_current_state_and_restores_it():
    task = _task()
    cand = torch.stack([torch.zeros(2, 4), torch.tensor([[1.0, 0.0] * 2] * 2), torch.tensor([[-1.0, 0.0] * 2] * 2)])
    cost = simulator_goal_cost(task, GOAL, frameskip=2)(cand)
    np.testing.assert_allclose(task.get_state(), START)  # the episode is where it was
    expected = []
    for c in cand.numpy():
        with restored_state(task):
            replay(task, c.reshape(-1, 2))
            expected.append(goal_distance(task, GOAL))
    np.testing.assert_allclose(cost.numpy(), expected, rtol=1e-6)
    assert cost[1] < cost[0] < cost[2]  # towards the goal beats standing, standing beats away


def test_oracle_reaches_an_easy_goal_on_wall_without_simulator_feedback(wall_checkpoint):
    wm = load_world_model(wall_checkpoint[0])
    cfg = PlanEvalConfig(checkpoint=str(wall_checkpoint[0]), planner="oracle", horizon=2, execute=2, samples=32,
                         topk=4, iterations=3, max_replans=8)
    st = resolve_protocol(cfg, "wall", wm.frameskip, 50)
    env = TCWMPlanningEnv("wall", wm, max_episode_steps=st.max_steps)
    agent = OracleAgent(wm, CEMConfig(horizon=2, execute=2, samples=32, topk=4, iterations=3, max_replans=8), env)
    row = _episode(env, agent, cfg, st, 0, {"start_state": START, "goal_state": GOAL}, 0, keep_frames=False)
    assert row["success"] and not row["success_at_start"] and row["plans"] <= 4 and row["sim_checks"] == 0
    env.reset(seed=0, options={"goal_image": env.goal_frame})
    agent.reset()
    with pytest.raises(ValueError, match="goal state"):
        agent.env_actions()
