"""CEM: the generic optimiser, the world-model objective and the receding-horizon agent."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from conftest import write_dot_dataset

from agents.cem import CEMAgent, CEMConfig, CEMPlanner, latent_goal_cost
from agents.common import split_frameskip
from tcwm_gym.data.embed import embed_dataset
from tcwm_gym.encoders import load_encoder
from tcwm_gym.world_model import load_world_model
from tcwm_gym.world_model.api import TCWMWorldModel, build_model
from tcwm_gym.world_model.train import TrainConfig, train

SMALL = dict(num_hist=2, frameskip=2, d_z=16, d_s=4, pred_depth=1, pred_heads=2, pred_mlp_dim=32,
             proprio_emb_dim=4, action_emb_dim=4)


class Recorder:
    """A quadratic cost ||a - a*||^2 that keeps every batch it is asked to score."""

    def __init__(self, target: torch.Tensor) -> None:
        self.target, self.calls = target, []

    def __call__(self, a: torch.Tensor) -> torch.Tensor:
        cost = ((a - self.target) ** 2).sum((1, 2))
        self.calls.append((a.clone(), cost.clone()))
        return cost


def _target(k=5, da=2, seed=0):
    return torch.from_numpy(np.random.default_rng(seed).uniform(-0.8, 0.8, (k, da)).astype(np.float32))


# ---------------------------------------------------------------------- generic optimiser
def test_cem_converges_on_a_quadratic_and_calls_once_per_iteration():
    target = _target()
    rec = Recorder(target)
    cfg = CEMConfig()
    best, info = CEMPlanner(cfg).optimize(rec, (5, 2))
    assert best.shape == (5, 2)
    assert (best - target).abs().max() < 0.05
    assert len(rec.calls) == cfg.iterations == info["iterations"]
    assert all(a.shape == (cfg.samples, 5, 2) for a, _ in rec.calls)
    assert all(float(a.abs().max()) <= 1.0 for a, _ in rec.calls)  # clipped to the action box
    assert info["cost"] == pytest.approx(float(rec.calls[-1][1].min()))
    assert len(info["costs"]) == cfg.iterations and info["costs"][-1] < info["costs"][0]
    assert info["time_s"] > 0


def test_sample_zero_is_the_mean_refitted_on_the_elites():
    rec = Recorder(_target(seed=1))
    cfg = CEMConfig(samples=50, topk=5, iterations=4)
    init = torch.full((5, 2), 0.25)
    CEMPlanner(cfg).optimize(rec, (5, 2), init_mean=init)
    torch.testing.assert_close(rec.calls[0][0][0], init)
    for (a, c), (a_next, _) in zip(rec.calls, rec.calls[1:]):
        elites = a[torch.argsort(c)[: cfg.topk]]
        torch.testing.assert_close(a_next[0], elites.mean(0))


def test_elite_refit_shrinks_the_sampling_spread():
    rec = Recorder(_target(seed=2))
    cfg = CEMConfig(init_std=1.0, min_std=0.01)
    _, info = CEMPlanner(cfg).optimize(rec, (5, 2))
    spreads = [float(a[1:].std(0).mean()) for a, _ in rec.calls]
    assert spreads[1] < spreads[0] and spreads[-1] < 0.1 * spreads[0]
    assert info["std"] < cfg.init_std


def test_min_std_floor_and_nan_costs_are_never_elites():
    cfg = CEMConfig(samples=40, topk=4, iterations=3, min_std=0.2)

    def cost(a):
        c = a.pow(2).sum((1, 2))
        c[a[:, 0, 0] < 0] = float("nan")  # a "diverged" half of the population
        return c

    best, info = CEMPlanner(cfg).optimize(cost, (3, 2))
    assert np.isfinite(info["cost"]) and float(best[0, 0]) >= 0
    assert info["std"] >= 0.2 - 1e-6


def test_seeded_runs_repeat_and_reseed_restarts_the_noise():
    rec = Recorder(_target(seed=3))
    cfg = CEMConfig(samples=30, topk=3, iterations=3, seed=7)
    a, _ = CEMPlanner(cfg).optimize(rec, (5, 2))
    planner = CEMPlanner(cfg)
    b, _ = planner.optimize(rec, (5, 2))
    c, _ = planner.optimize(rec, (5, 2))
    planner.reseed(7)
    d, _ = planner.optimize(rec, (5, 2))
    torch.testing.assert_close(a, b)
    torch.testing.assert_close(a, d)
    assert not torch.equal(a, c)


def test_warm_start_shift_and_bad_inputs():
    plan = torch.arange(10, dtype=torch.float32).reshape(5, 2)
    torch.testing.assert_close(CEMPlanner.shift(plan, 2), torch.cat([plan[2:], torch.zeros(2, 2)]))
    torch.testing.assert_close(CEMPlanner.shift(plan, 0), plan)
    with pytest.raises(ValueError, match="cannot shift"):
        CEMPlanner.shift(plan, 6)
    with pytest.raises(ValueError, match="init_mean has shape"):
        CEMPlanner(CEMConfig(iterations=1)).optimize(lambda a: a.sum((1, 2)), (5, 2), init_mean=torch.zeros(4, 2))
    with pytest.raises(ValueError, match="return \\(N,\\)"):
        CEMPlanner(CEMConfig(iterations=1)).optimize(lambda a: a.sum(), (5, 2))
    with pytest.raises(ValueError, match="no cost function"):
        CEMPlanner(CEMConfig(iterations=1)).optimize(None, (5, 2))
    for bad in (dict(topk=400), dict(execute=6), dict(samples=0), dict(min_std=2.0)):
        with pytest.raises(ValueError, match="CEMConfig"):
            CEMConfig(**bad)


def test_default_objective_and_frameskip_split():
    target = _target(k=2, da=4)
    best, _ = CEMPlanner(CEMConfig(iterations=6), objective=Recorder(target)).optimize(None, (2, 4))
    assert (best - target).abs().max() < 0.1
    chunk = np.arange(8, dtype=np.float32).reshape(2, 4)
    np.testing.assert_array_equal(split_frameskip(chunk, 2), [[0, 1], [2, 3], [4, 5], [6, 7]])
    with pytest.raises(ValueError, match="frameskip"):
        split_frameskip(chunk, 3)


# ---------------------------------------------------------------------- world-model objective
@pytest.fixture(scope="module")
def wm(tmp_path_factory):
    root = tmp_path_factory.mktemp("cem")
    path = write_dot_dataset(root / "dots.h5", episodes=5, length=24, size=16)
    cache = embed_dataset(path, load_encoder("random", dim=24, grid=2, input_size=16, seed=0), progress=False)
    cfg = TrainConfig(dataset=str(path), cache=str(cache), out=str(root / "run"), steps=4,
                      batch_size=8, val_batches=1, vis_steps=0)
    train(cfg, SMALL, progress=False)
    return load_world_model(root / "run" / "best.safetensors")


def _latent(wm, seed=0):
    frames = np.random.default_rng(seed).integers(0, 255, (1, 16, 16, 3), dtype=np.uint8)
    return wm.encode(frames, np.zeros((1, 4), np.float32))[0]  # (N, d)


def test_objective_rolls_out_all_candidates_in_one_batched_call(wm, monkeypatch):
    z0, zg = _latent(wm, 0), _latent(wm, 1)
    calls = []
    real = wm.rollout

    def spy(z_hist, actions, **kw):
        calls.append((tuple(z_hist.shape), tuple(actions.shape)))
        return real(z_hist, actions, **kw)

    monkeypatch.setattr(wm, "rollout", spy)
    cost = latent_goal_cost(wm, z0, zg)(torch.rand(300, 5, 4) * 2 - 1)
    assert cost.shape == (300,) and torch.isfinite(cost).all()
    assert calls == [((300, 1, 4, 16), (300, 5, 4))]


def test_goal_from_a_known_sequence_scores_that_sequence_best(wm):
    z0 = _latent(wm, 0)
    rng = np.random.default_rng(0)
    known = torch.from_numpy(rng.uniform(-1, 1, (5, 4)).astype(np.float32))
    z_goal, p_goal = wm.rollout(z0[None, None], known[None], return_proprio=True)
    cand = torch.cat([known[None], torch.from_numpy(rng.uniform(-1, 1, (299, 5, 4)).astype(np.float32))])
    c = latent_goal_cost(wm, z0, z_goal[0, -1])(cand)
    assert int(torch.argmin(c)) == 0 and float(c[0]) < 1e-8 < float(c[1:].min())
    cp = latent_goal_cost(wm, z0, z_goal[0, -1], alpha_proprio=1.0, goal_proprio=p_goal[0, -1])(cand)
    assert int(torch.argmin(cp)) == 0 and (cp[1:] > c[1:]).all()  # the proprio term adds a positive part
    with pytest.raises(ValueError, match="goal_proprio"):
        latent_goal_cost(wm, z0, z_goal[0, -1], alpha_proprio=1.0)


def test_history_latents_need_their_actions(wm):
    z0, z1 = _latent(wm, 0), _latent(wm, 1)
    a_hist = np.zeros((1, 4), np.float32)
    c = latent_goal_cost(wm, torch.stack([z0, z1]), z1, a_hist=a_hist)(torch.zeros(3, 5, 4))
    assert c.shape == (3,)
    with pytest.raises(ValueError, match="a_hist"):
        latent_goal_cost(wm, torch.stack([z0, z1]), z1)(torch.zeros(3, 5, 4))


def test_dinowm_objective_compares_visual_channels_unless_alpha(wm):
    header = copy.deepcopy(wm.header)
    header["model"]["method"] = "dinowm"
    torch.manual_seed(0)
    dwm = TCWMWorldModel(build_model(header), header, encoder=None)
    tokens = torch.randn(2, 4, 24)
    z = dwm.encode_tokens(tokens, np.zeros((2, 4), np.float32))  # (2, N, 24 + 4)
    acts = torch.rand(6, 5, 4) * 2 - 1
    z_last = dwm.rollout(z[:1, None].expand(6, 1, 4, 28), acts)[:, -1]
    c0 = latent_goal_cost(dwm, z[0], z[1])(acts)
    torch.testing.assert_close(c0, (z_last - z[1])[..., :24].pow(2).mean((1, 2)))
    c1 = latent_goal_cost(dwm, z[0], z[1], alpha_proprio=2.0)(acts)
    torch.testing.assert_close(c1 - c0, 2.0 * (z_last - z[1])[..., 24:].pow(2).mean((1, 2)))


def test_agent_plans_executes_and_warm_starts(wm, monkeypatch):
    cfg = CEMConfig(samples=64, topk=8, iterations=3, execute=2, max_replans=2)
    agent = CEMAgent(wm, cfg)
    z0 = _latent(wm, 0)
    known = torch.from_numpy(np.random.default_rng(1).uniform(-1, 1, (5, 4)).astype(np.float32))
    zg = wm.rollout(z0[None, None], known[None])[0, -1]
    plan = agent.plan(z0, zg)
    assert plan.shape == (5, 4) and plan.dtype == np.float32 and np.abs(plan).max() <= 1.0
    assert agent.last_info["costs"][-1] < agent.last_info["costs"][0]
    agent.reset()
    seen = []
    real = agent.planner.optimize
    monkeypatch.setattr(agent.planner, "optimize", lambda fn, shape, init_mean=None, stop=None: (
        seen.append(init_mean), real(fn, shape, init_mean, stop))[1])
    chunk = agent.act(z0, zg)
    first = agent._prev.clone()  # the mean in standardised units; the chunk is its raw, clipped image
    assert chunk.shape == (2, 4) and seen[0] is None
    np.testing.assert_allclose(chunk, agent.planner.scale.to_raw(first[:2]).numpy(), atol=1e-6)
    env = agent.env_actions(z0, zg)
    assert env.shape == (4, 2)  # execute 2 model steps x frameskip 2 env steps
    torch.testing.assert_close(seen[1], CEMPlanner.shift(first, 2))  # warm start: the plan shifted by 2
    assert len(agent.plan_times) == 2 and agent.exhausted
    with pytest.raises(RuntimeError, match="budget"):
        agent.act(z0, zg)


def test_agent_plans_through_a_given_rollout_with_history(wm):
    z0, z1 = _latent(wm, 0), _latent(wm, 1)
    calls = []

    def imagine(z_hist, actions, a_hist=None, return_proprio=False):  # e.g. TCWMPlanningEnv.imagine
        calls.append((tuple(z_hist.shape), None if a_hist is None else tuple(a_hist.shape)))
        return wm.rollout(z_hist, actions, a_hist=a_hist, return_proprio=return_proprio)

    cfg = CEMConfig(samples=16, topk=4, iterations=2, execute=1, max_replans=3, seed=0)
    via = CEMAgent(wm, cfg, rollout=imagine).act(torch.stack([z0, z1]), z1, a_hist=np.zeros((1, 4), np.float32))
    assert calls == [((16, 2, 4, 16), (16, 1, 4))] * 2  # one batched call per CEM iteration, history kept
    direct = CEMAgent(wm, cfg).act(torch.stack([z0, z1]), z1, a_hist=np.zeros((1, 4), np.float32))
    np.testing.assert_allclose(via, direct)
