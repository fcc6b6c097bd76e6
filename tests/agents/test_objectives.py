"""The proprio term of the planning cost (alpha_proprio > 0) for every method, through the env and tcwm plan."""

from __future__ import annotations

import copy
from types import SimpleNamespace

import numpy as np
import pytest
import torch

import agents.cem as cem_module
from agents.cem import CEMAgent, CEMConfig
from agents.objectives import latent_goal_cost, position_dims, proprio_term_kind
from agents.plan_eval import PlanEvalConfig, run_plan_eval
from tcwm_gym.envs.planning_env import TCWMPlanningEnv
from tcwm_gym.world_model import load_world_model
from tcwm_gym.world_model.api import TCWMWorldModel, build_model


@pytest.fixture(scope="module")
def wm(wall_checkpoint):
    return load_world_model(wall_checkpoint[0])


def _variant(wm, **model):
    """An untrained model of another method / ablation with the tiny checkpoint's sizes and encoder."""
    header = copy.deepcopy(wm.header)
    header["model"].update(model)
    if model.get("method") == "dinowm" or model.get("use_align") is False:
        header["task_dims"] = []
    torch.manual_seed(0)
    return TCWMWorldModel(build_model(header), header, encoder=wm.encoder)


def test_each_method_gets_its_proprio_term(wm):
    assert proprio_term_kind(wm) == "head"
    assert proprio_term_kind(_variant(wm, method="dinowm")) == "channels"
    no_head = _variant(wm, use_sdyn=False)
    assert no_head.model.proprio_head is None and len(no_head.task_dims) > 0
    assert proprio_term_kind(no_head) == "zs"
    bare = SimpleNamespace(method="muzero", model=SimpleNamespace(proprio_head=None), task_dims=np.array([]))
    with pytest.raises(ValueError, match="--alpha-proprio 0"):
        proprio_term_kind(bare)


def test_zs_term_compares_the_pooled_task_block(wm):
    m = _variant(wm, use_sdyn=False)
    z = m.encode_tokens(torch.randn(2, 4, 24), np.zeros((2, 4), np.float32))
    acts = torch.rand(5, 3, 4) * 2 - 1
    z_last = m.rollout(z[:1, None].expand(5, 1, 4, 16), acts)[:, -1]
    c0 = latent_goal_cost(m, z[0], z[1])(acts)
    c1 = latent_goal_cost(m, z[0], z[1], alpha_proprio=0.5)(acts)
    dims = torch.as_tensor(m.task_dims)
    expected = 0.5 * (z_last.mean(-2)[:, dims] - z[1].mean(-2)[dims]).pow(2).mean(1)
    torch.testing.assert_close(c1 - c0, expected)


def test_env_keeps_the_goal_proprio(wm):
    env = TCWMPlanningEnv("wall", wm)
    env.reset(seed=3)
    # Wall's proprio is its state (x, y, vx, vy): the goal proprio is the goal state's.
    np.testing.assert_allclose(env.goal_proprio, env.goal_state.astype(np.float32))
    frame = env.goal_frame
    env.reset(seed=3, options={"goal_image": frame})
    assert env.goal_proprio is None  # unknown: a goal image without its proprio
    env.reset(seed=3, options={"goal_image": frame, "goal_proprio": np.ones(4, np.float32)})
    np.testing.assert_array_equal(env.goal_proprio, np.ones(4, np.float32))
    start = np.array([10.0, 40.0, 0.0, 0.0])
    env.reset(seed=3, options={"start_state": start, "goal_state": np.array([20.0, 40.0, 0.0, 0.0])})
    np.testing.assert_allclose(env.task.get_state(), start)
    np.testing.assert_allclose(env.goal_proprio, [20.0, 40.0, 0.0, 0.0])


@pytest.mark.parametrize("method", ["tcwm", "dinowm"])
def test_cem_plans_with_alpha_proprio_through_the_env(wm, method):
    m = wm if method == "tcwm" else _variant(wm, method="dinowm")
    env = TCWMPlanningEnv("wall", m)
    env.reset(seed=5)
    agent = CEMAgent(m, CEMConfig(horizon=2, samples=16, topk=4, iterations=2, execute=1, alpha_proprio=1.0),
                     rollout=env.imagine)
    actions = agent.env_actions(env.current_latent(), env.goal_latent(), goal_proprio=env.goal_proprio)
    assert actions.shape == (m.frameskip, 2) and np.isfinite(agent.last_info["cost"])
    if method == "tcwm":
        with pytest.raises(ValueError, match="goal_proprio"):
            agent.env_actions(env.current_latent(), env.goal_latent())


def test_plan_eval_passes_the_goal_proprio(tmp_path, wall_checkpoint, monkeypatch):
    seen = []
    real = cem_module.latent_goal_cost

    def spy(wm, z_hist, z_goal, alpha, goal_proprio, *rest, **kw):
        seen.append((alpha, None if goal_proprio is None else np.array(goal_proprio)))
        return real(wm, z_hist, z_goal, alpha, goal_proprio, *rest, **kw)

    monkeypatch.setattr(cem_module, "latent_goal_cost", spy)
    cfg = PlanEvalConfig(checkpoint=str(wall_checkpoint[0]), episodes=1, max_steps=4, horizon=2, samples=8, topk=2,
                         iterations=1, execute=1, alpha_proprio=1.0, out=str(tmp_path / "p"), strip_episodes=0)
    s = run_plan_eval(cfg, progress=False)
    assert s["settings"]["alpha_proprio"] == 1.0 and seen and all(a == 1.0 and p is not None for a, p in seen)
    env = TCWMPlanningEnv("wall", wall_checkpoint[0])
    env.reset(seed=99)
    np.testing.assert_allclose(seen[0][1], env.goal_proprio)  # episode 0 = seed 99: that episode's goal


def test_position_dims_leave_out_every_tasks_velocities():
    from tcwm_gym.tasks import task_spec

    assert position_dims(task_spec("wall").proprio_names).tolist() == [0, 1]
    assert position_dims(task_spec("pusht").proprio_names).tolist() == [0, 1, 4]  # contact is not a velocity
    assert position_dims(task_spec("reacher").proprio_names).tolist() == [0, 1, 2, 3]
    lift = task_spec("lift").proprio_names
    kept = [lift[i] for i in position_dims(lift)]
    assert len(kept) == len(lift) - 9 and not any("vel" in n for n in kept) and "robot0_eef_pos[0]" in kept
    with pytest.raises(ValueError, match="no velocity"):
        position_dims(("x", "y"))
    with pytest.raises(ValueError, match="only velocity"):
        position_dims(("vx", "vy"))


def test_positions_term_compares_the_head_without_velocities(wm):
    z = wm.encode_tokens(torch.randn(2, 4, 24), np.zeros((2, 4), np.float32))
    acts = torch.rand(5, 3, 4) * 2 - 1
    goal_p = np.array([10.0, 20.0, 3.0, -3.0], np.float32)
    _, p = wm.rollout(z[:1, None].expand(5, 1, 4, 16), acts, return_proprio=True)
    c0 = latent_goal_cost(wm, z[0], z[1])(acts)
    c_all = latent_goal_cost(wm, z[0], z[1], alpha_proprio=2.0, goal_proprio=goal_p)(acts)
    c_pos = latent_goal_cost(wm, z[0], z[1], alpha_proprio=2.0, goal_proprio=goal_p, proprio_dims="positions")(acts)
    diff = wm.proprio_norm(p[:, -1]) - wm.proprio_norm(torch.as_tensor(goal_p).reshape(1, -1))
    torch.testing.assert_close(c_pos - c0, 2.0 * diff[:, :2].pow(2).mean(1))  # Wall: x, y of (x, y, vx, vy)
    torch.testing.assert_close(c_all - c0, 2.0 * diff.pow(2).mean(1))
    assert not torch.allclose(c_pos, c_all)


def test_positions_term_needs_a_proprio_head(wm):
    z = wm.encode_tokens(torch.randn(2, 4, 24), np.zeros((2, 4), np.float32))
    for m in (_variant(wm, use_sdyn=False), _variant(wm, method="dinowm")):
        with pytest.raises(ValueError, match="--proprio-dims all"):
            latent_goal_cost(m, z[0], z[1], alpha_proprio=1.0, goal_proprio=np.zeros(4), proprio_dims="positions")
        latent_goal_cost(m, z[0], z[1], proprio_dims="positions")  # alpha 0: no term to restrict, no error
    with pytest.raises(ValueError, match="not one of"):
        CEMConfig(proprio_dims="speeds")


def test_plan_eval_passes_the_proprio_dims(tmp_path, wall_checkpoint, monkeypatch):
    seen = []
    real = cem_module.latent_goal_cost

    def spy(*args, **kw):
        seen.append(kw.get("proprio_dims"))
        return real(*args, **kw)

    monkeypatch.setattr(cem_module, "latent_goal_cost", spy)
    cfg = PlanEvalConfig(checkpoint=str(wall_checkpoint[0]), episodes=1, max_steps=2, horizon=2, samples=8, topk=2,
                         iterations=1, execute=1, alpha_proprio=1.0, proprio_dims="positions",
                         out=str(tmp_path / "p"), strip_episodes=0)
    s = run_plan_eval(cfg, progress=False)
    assert seen and set(seen) == {"positions"} and s["config"]["proprio_dims"] == "positions"
    from agents.plan_eval import _fingerprint

    assert "proprio_dims" in _fingerprint(cfg)
    assert "proprio_dims" not in _fingerprint(PlanEvalConfig(checkpoint=str(wall_checkpoint[0])))  # old logs resume
