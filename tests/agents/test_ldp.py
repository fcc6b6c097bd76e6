"""LDP end to end on a tiny world model: training data, train_ldp, save / load, acting."""

from __future__ import annotations

import dataclasses
import json
import types

import numpy as np
import pytest
import torch
from conftest import make_episode, write_dot_dataset

from agents.diffusion import InverseDynamics, LatentPlanner
from agents.ldp import LDPAgent, LDPConfig, _latent_dims, medoid_index, train_ldp
from agents.ldp_data import build_ldp_data
from tcwm_gym.data import DatasetWriter
from tcwm_gym.data.dataset import OfflineDataset
from tcwm_gym.data.embed import EmbeddingCache, embed_dataset
from tcwm_gym.encoders import load_encoder
from tcwm_gym.errors import CheckpointError
from tcwm_gym.world_model import load_world_model
from tcwm_gym.world_model.train import TrainConfig, train
from tcwm_gym.world_model.windows import Normalizer, group_actions

SMALL = dict(num_hist=2, frameskip=2, d_z=16, d_s=4, pred_depth=1, pred_heads=2, pred_mlp_dim=32,
             proprio_emb_dim=4, action_emb_dim=4)
TINY = LDPConfig(horizon=4, execute=2, diffusion_steps=10, planner_hidden=32, planner_depth=1, idm_hidden=32,
                 idm_depth=1, steps=60, batch_size=32, lr=2e-3)


def _enc():
    return load_encoder("random", dim=24, grid=2, input_size=16, seed=0)


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("ldp")
    path = write_dot_dataset(root / "dots.h5", episodes=5, length=24, size=16)
    cache = embed_dataset(path, _enc(), progress=False)
    cfg = TrainConfig(dataset=str(path), cache=str(cache), out=str(root / "run"), steps=4,
                      batch_size=8, val_batches=1, vis_steps=0)
    train(cfg, SMALL, progress=False)
    wm = load_world_model(root / "run" / "best.safetensors")
    metrics = train_ldp(wm, path, cache, TINY, root / "ldp", progress=False)
    return root, path, cache, wm, metrics


def _z(wm, seed):
    frames = np.random.default_rng(seed).integers(0, 255, (1, 16, 16, 3), dtype=np.uint8)
    return wm.encode(frames, np.zeros((1, 4), np.float32))[0]


def test_training_data_sits_on_the_frameskip_grid(setup):
    _, path, cache, wm, _ = setup
    data = build_ldp_data(wm, path, cache, np.arange(wm.latent_dim), horizon=4)
    fs = wm.frameskip
    assert data.summary["success_filter"] is False and data.summary["episodes"] == 5  # dots record no success
    assert data.summary["planner_windows"] == 5 * (24 - fs) and data.summary["idm_pairs"] == 5 * (24 - fs)
    steps = np.diff(np.c_[data.now_idx, data.plan_idx], axis=1)
    assert set(np.unique(steps)) <= {0, fs} and (steps[:, 0] == fs).all()  # padding repeats the last grid frame
    assert (data.plan_idx <= data.end_idx[:, None]).all() and (data.lo_idx == data.plan_idx[:, -1]).all()
    np.testing.assert_allclose(data.latents.mean(0), 0, atol=1e-4)  # standardised on the planner frames
    with OfflineDataset(path) as ds, EmbeddingCache(cache) as ec:
        ep = ds.episode(0, keys=("proprio", "actions"))
        z = wm.encode_tokens(torch.from_numpy(ec.tokens(ds.names[0])), ep["proprio"]).mean(1).numpy()
        acts0 = ep["actions"]
    np.testing.assert_allclose(data.latents[:24], data.latent_norm(z), atol=1e-5)
    np.testing.assert_array_equal(data.pair_idx[3], [3, 3 + fs])
    np.testing.assert_array_equal(data.actions[3], group_actions(acts0, 3, fs, 1)[0])


def test_only_successful_episodes_train_the_planner(setup, tmp_path):
    _, _, _, wm, _ = setup
    w = DatasetWriter(tmp_path / "mixed.h5", {"task": "wall", "policy": "random", "seed": 0, "image_size": 16,
                                              "max_steps": 12, "policy_kwargs": {}, "version": "test"})
    for i in range(4):
        w.add(make_episode(i, length=12, size=16))  # success = i % 2
    path = w.finalize()
    cache = embed_dataset(path, _enc(), progress=False)
    data = build_ldp_data(wm, path, cache, np.arange(wm.latent_dim), horizon=3)
    assert data.summary["success_filter"] is True and data.summary["episodes"] == 2
    assert data.summary["planner_windows"] == 2 * (12 - wm.frameskip) == data.summary["idm_pairs"]
    every = build_ldp_data(wm, path, cache, np.arange(wm.latent_dim), horizon=3, idm_all_episodes=True)
    assert every.summary["idm_pairs"] == 4 * (12 - wm.frameskip) and every.summary["planner_windows"] == 2 * 10


def test_train_ldp_writes_files_and_lowers_both_losses(setup):
    root, _, _, _, m = setup
    out = root / "ldp"
    assert {p.name for p in out.iterdir()} == {"ldp.pt", "ldp.json", "metrics.json", "loss.csv", "loss.png"}
    curve = (out / "loss.csv").read_text().splitlines()
    assert curve[0] == "step,planner_loss,idm_loss" and int(curve[-1].split(",")[0]) == TINY.steps
    assert m["planner_loss"] < m["planner_loss_first"] and m["idm_loss"] < m["idm_loss_first"]
    assert m["steps"] == TINY.steps and m["latent_dim"] == 16 and m["success_filter"] is False
    meta = json.loads((out / "ldp.json").read_text())
    assert meta["action_width"] == 4 and meta["config"]["horizon"] == TINY.horizon
    assert json.loads((out / "metrics.json").read_text())["idm_pairs"] == m["idm_pairs"]


def test_loaded_agent_acts_in_the_action_box(setup):
    root, _, _, wm, _ = setup
    agent = LDPAgent.load(root / "ldp", wm, seed=0)
    z0, zg = _z(wm, 0), _z(wm, 1)
    chunk = agent.act(z0, zg)
    assert chunk.shape == (TINY.execute, wm.frameskip * wm.action_dim) and chunk.dtype == np.float32
    assert np.isfinite(chunk).all() and np.abs(chunk).max() <= 1.0
    assert agent.env_actions(z0[None], zg).shape == (TINY.execute * wm.frameskip, wm.action_dim)
    assert agent.plan_latents(z0, zg).shape == (TINY.horizon, 16) and len(agent.plan_times) == 2
    with pytest.raises(ValueError, match="z_goal"):
        agent.act(z0)


def test_execute_is_chosen_at_load_time_without_changing_the_plan(setup):
    root, _, _, wm, _ = setup
    z0, zg = _z(wm, 0), _z(wm, 1)
    trained = LDPAgent.load(root / "ldp", wm, seed=3)
    short = LDPAgent.load(root / "ldp", wm, seed=3, execute=1)
    assert short.config.execute == 1 and trained.config.execute == TINY.execute
    assert short.act(z0, zg).shape == (1, wm.frameskip * wm.action_dim)
    trained.reset(3), short.reset(3)
    np.testing.assert_array_equal(short.plan_latents(z0, zg), trained.plan_latents(z0, zg))  # same weights, noise
    with pytest.raises(ValueError, match="execute"):
        LDPAgent.load(root / "ldp", wm, execute=TINY.horizon + 1)


def test_medoid_is_the_sample_nearest_the_others():
    plans = torch.tensor([[[0.0, 0.0]], [[1.0, 0.0]], [[0.9, 0.1]], [[5.0, 5.0]]])
    assert medoid_index(plans) == 2  # summed distance: 7.9, 7.2, 7.1, 21.4
    assert medoid_index(plans[:1]) == 0


def test_several_plan_samples_execute_one_of_them_and_one_sample_is_the_old_plan(setup):
    root, _, _, wm, _ = setup
    z0, zg = _z(wm, 0), _z(wm, 1)
    one = LDPAgent.load(root / "ldp", wm, seed=3)
    also_one = LDPAgent.load(root / "ldp", wm, seed=3, plan_samples=1)
    many = LDPAgent.load(root / "ldp", wm, seed=3, plan_samples=8)
    assert many.config.plan_samples == 8 and one.config.plan_samples == 1
    np.testing.assert_array_equal(also_one.plan_latents(z0, zg), one.plan_latents(z0, zg))
    # The medoid is one of the 8 plans drawn from the same noise stream (the sampler's own batch of 8).
    torch_gen = torch.Generator().manual_seed(3)
    c_now = many.condition(z0)[None].expand(8, -1)
    c_goal = many.condition(zg)[None].expand(8, -1)
    drawn = many.schedule.sample(lambda x, t: many.planner(x, t, c_now, c_goal), (8, TINY.horizon, 16),
                                 generator=torch_gen, clip=TINY.latent_clip)
    chosen = many.plan_latents(z0, zg)
    assert chosen.shape == (TINY.horizon, 16)
    np.testing.assert_array_equal(chosen, drawn[medoid_index(drawn)])
    assert many.act(z0, zg).shape == (TINY.execute, wm.frameskip * wm.action_dim)
    with pytest.raises(ValueError, match="plan_samples"):
        LDPAgent.load(root / "ldp", wm, plan_samples=0)


def test_batched_decoding_of_one_plan_is_the_single_decoding(setup):
    root, _, _, wm, _ = setup
    agent = LDPAgent.load(root / "ldp", wm, seed=5)
    z0, zg = _z(wm, 0), _z(wm, 1)
    plan = agent.plan_latents(z0, zg)
    c_now = agent.features(z0)
    agent.reset(6)
    single = agent.decode_actions(c_now, plan)
    agent.reset(6)
    batched = agent.decode_actions(c_now, plan[None])
    assert single.shape == (TINY.horizon, 4) and batched.shape == (1, TINY.horizon, 4)
    np.testing.assert_array_equal(batched[0], single)


def test_model_errors_vanish_on_the_world_models_own_imagination(setup):
    root, _, _, wm, _ = setup
    agent = LDPAgent.load(root / "ldp", wm, seed=0)
    z0 = _z(wm, 0)
    acts = torch.rand(3, 2, 4, generator=torch.Generator().manual_seed(0)) * 2 - 1
    imagined = agent.features(wm.rollout(z0.expand(3, 1, *z0.shape), acts))
    err = agent.model_errors(z0, imagined.clone(), acts)
    assert err.shape == (3,) and float(err.max()) < 1e-8
    off = imagined.clone()
    off[1] += 0.5  # plan 1 asks for latents its actions do not reach
    err = agent.model_errors(z0, off, acts)
    assert float(err[1]) == pytest.approx(0.25, rel=1e-4) and float(err[[0, 2]].max()) < 1e-8


def test_model_selection_runs_the_sample_the_world_model_says_its_actions_realise(setup):
    root, _, _, wm, _ = setup
    z0, zg = _z(wm, 0), _z(wm, 1)
    agent = LDPAgent.load(root / "ldp", wm, seed=3, plan_samples=8, plan_select="model")
    assert agent.config.plan_select == "model"
    h_a = TINY.execute
    agent.reset(3)  # the same noise stream act draws from: 8 plans, then their 8 decodings in one chain
    plans = agent.sample_plans(z0, zg)[:, :h_a]
    candidates = agent.decode_actions(agent.features(z0), plans)
    err = agent.model_errors(z0, plans, candidates)
    agent.reset(3)
    chosen = agent.act(z0, zg)
    np.testing.assert_array_equal(chosen, candidates[int(err.argmin())].clamp(-1, 1).numpy())
    agent.reset(3)
    medoid = LDPAgent.load(root / "ldp", wm, seed=3, plan_samples=8).act(z0, zg)
    assert not np.array_equal(medoid, chosen) or int(err.argmin()) == medoid_index(agent.sample_plans(z0, zg))
    with pytest.raises(ValueError, match="plan_select"):
        LDPAgent.load(root / "ldp", wm, plan_select="best")


def test_save_load_round_trip_gives_identical_actions(setup, tmp_path):
    _, _, _, wm, _ = setup
    torch.manual_seed(4)
    cfg = LDPConfig(horizon=3, execute=2, diffusion_steps=8, planner_hidden=16, planner_depth=1, idm_hidden=16,
                    idm_depth=1, goal_conditioned=False)
    d = wm.latent_dim
    norm = Normalizer(np.linspace(-1, 1, d).astype(np.float32), np.full(d, 2.0, np.float32))
    agent = LDPAgent(wm, LatentPlanner(d, 3, False, 16, 1), InverseDynamics(d, 4, 16, 1), cfg, norm,
                     np.arange(d), seed=5)
    z0 = _z(wm, 2)
    first = agent.act(z0)
    agent.save(tmp_path / "agent")
    loaded = LDPAgent.load(tmp_path / "agent", wm, seed=5)
    np.testing.assert_array_equal(loaded.act(z0), first)
    np.testing.assert_array_equal(loaded.latent_norm.std, norm.std)
    loaded.reset(6)
    assert not np.array_equal(loaded.act(z0), first)  # another seed, other noise


def test_load_and_config_errors(setup, tmp_path):
    root, _, _, wm, _ = setup
    with pytest.raises(CheckpointError, match="holds no"):
        LDPAgent.load(tmp_path, wm)
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "ldp.pt").write_bytes((root / "ldp" / "ldp.pt").read_bytes())
    meta = json.loads((root / "ldp" / "ldp.json").read_text())
    (bad / "ldp.json").write_text(json.dumps({**meta, "action_width": 6}))
    with pytest.raises(CheckpointError, match="retrain"):
        LDPAgent.load(bad, wm)
    with pytest.raises(ValueError, match="execute"):
        LDPConfig(horizon=2, execute=3)
    np.testing.assert_array_equal(_latent_dims(wm, "task"), wm.task_dims)
    with pytest.raises(ValueError, match="latent='pooled'"):
        _latent_dims(types.SimpleNamespace(latent_dim=8, task_dims=np.array([], np.int64)), "task")


def test_future_goals_and_task_latents_train_without_saving(setup):
    _, path, cache, wm, _ = setup
    cfg = dataclasses.replace(TINY, goal="future", latent="task", steps=5)
    m = train_ldp(wm, path, cache, cfg, out=None, progress=False)
    assert m["latent_dim"] == len(wm.task_dims) > 0 and "out" not in m
    assert np.isfinite([m["planner_loss"], m["idm_loss"]]).all()


def test_patch_conditioning_data_keeps_every_patch_and_floors_the_scale(setup):
    _, path, cache, wm, _ = setup
    plan = build_ldp_data(wm, path, cache, np.arange(wm.latent_dim), horizon=4)
    data = build_ldp_data(wm, path, cache, np.arange(wm.latent_dim), horizon=4, condition="patches")
    assert plan.cond is None and plan.cond_norm is None
    assert data.cond.shape == (len(data.latents), wm.num_tokens * wm.latent_dim)
    np.testing.assert_array_equal(data.latents, plan.latents)  # the planned latents are unchanged
    std = data.cond_norm.std
    # No dim is scaled up beyond the median dim: the lower half all share the floor.
    assert np.isclose(std, std.min()).mean() >= 0.5 and std.max() > std.min()
    # The conditioning rows are the flattened per-patch latents of the same frames.
    ds = OfflineDataset(path)
    with EmbeddingCache(cache, ds) as ec:
        ep = ds.episode(0, keys=("proprio",))
        z = wm.encode_tokens(torch.from_numpy(ec.tokens(ds.names[0])), ep["proprio"]).flatten(1).numpy()
    ds.close()
    np.testing.assert_allclose(data.cond[: len(z)], data.cond_norm(z), atol=1e-5)
    with pytest.raises(ValueError, match="'plan' or 'patches'"):
        build_ldp_data(wm, path, cache, np.arange(wm.latent_dim), horizon=4, condition="pixels")


def test_patch_conditioned_agent_trains_saves_and_sees_where_things_are(setup, tmp_path):
    _, path, cache, wm, _ = setup
    cfg = dataclasses.replace(TINY, condition="patches", steps=20)
    m = train_ldp(wm, path, cache, cfg, out=tmp_path / "p", progress=False)
    assert np.isfinite([m["planner_loss"], m["idm_loss"]]).all()
    agent = LDPAgent.load(tmp_path / "p", wm, seed=1)
    assert agent.planner.cond_dim == wm.num_tokens * wm.latent_dim
    z0, zg = _z(wm, 0), _z(wm, 1)
    assert agent.condition(z0).shape == (wm.num_tokens * wm.latent_dim,)
    # Swapping two patches leaves the pooled latent as it was but changes the conditioning.
    swapped = z0[[1, 0, *range(2, len(z0))]]
    np.testing.assert_allclose(agent.features(swapped), agent.features(z0), atol=1e-6)
    assert not torch.allclose(agent.condition(swapped), agent.condition(z0))
    chunk = agent.act(z0, zg)
    assert chunk.shape == (TINY.execute, wm.frameskip * wm.action_dim) and np.abs(chunk).max() <= 1.0
    again = LDPAgent.load(tmp_path / "p", wm, seed=1)
    agent.reset(1)
    np.testing.assert_array_equal(again.act(z0, zg), agent.act(z0, zg))
    state = torch.load(tmp_path / "p" / "ldp.pt", weights_only=True)
    del state["cond_mean"]
    torch.save(state, tmp_path / "p" / "ldp.pt")
    with pytest.raises(CheckpointError, match="patch statistics"):
        LDPAgent.load(tmp_path / "p", wm)
    with pytest.raises(ValueError, match="condition"):
        LDPConfig(condition="pixels")


def test_a_killed_training_resumes_from_its_state_with_the_same_result(setup, tmp_path, monkeypatch):
    import torch

    from agents import diffusion
    from agents.ldp import STATE

    _, path, cache, wm, _ = setup
    cfg = dataclasses.replace(TINY, steps=12)
    whole = train_ldp(wm, path, cache, cfg, tmp_path / "whole", progress=False, checkpoint_every=5)
    calls = {"n": 0}
    forward = diffusion.InverseDynamics.forward

    def dies_at_step_8(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 8:
            raise KeyboardInterrupt("killed")
        return forward(self, *args, **kwargs)

    monkeypatch.setattr(diffusion.InverseDynamics, "forward", dies_at_step_8)
    with pytest.raises(KeyboardInterrupt):
        train_ldp(wm, path, cache, cfg, tmp_path / "killed", progress=False, checkpoint_every=5)
    monkeypatch.setattr(diffusion.InverseDynamics, "forward", forward)
    assert (tmp_path / "killed" / STATE).exists() and not (tmp_path / "killed" / "ldp.pt").exists()
    again = train_ldp(wm, path, cache, cfg, tmp_path / "killed", progress=False, checkpoint_every=5)
    assert again["resumed_at_step"] == 5 and not (tmp_path / "killed" / STATE).exists()
    assert again["idm_loss"] == pytest.approx(whole["idm_loss"]) and again["planner_loss"] == whole["planner_loss"]
    a, b = (torch.load(tmp_path / d / "ldp.pt", weights_only=False) for d in ("whole", "killed"))
    for k in a["planner"]:
        torch.testing.assert_close(a["planner"][k], b["planner"][k])
    # A state of other settings is not resumed; a truncated one is refused with the fix.
    calls["n"] = 0
    monkeypatch.setattr(diffusion.InverseDynamics, "forward", dies_at_step_8)
    with pytest.raises(KeyboardInterrupt):
        train_ldp(wm, path, cache, cfg, tmp_path / "other", progress=False, checkpoint_every=5)
    monkeypatch.setattr(diffusion.InverseDynamics, "forward", forward)
    fresh = train_ldp(wm, path, cache, dataclasses.replace(cfg, lr=1e-3), tmp_path / "other", progress=False)
    assert "resumed_at_step" not in fresh and fresh["steps"] == 12
    (tmp_path / "killed" / STATE).write_bytes(b"\x80\x02truncated")
    with pytest.raises(ValueError, match="corrupt or truncated.*delete it"):
        train_ldp(wm, path, cache, cfg, tmp_path / "killed", progress=False)


def test_the_proprio_readout_recovers_a_linear_proprio_and_drops_constant_dims():
    from agents.ldp_data import fit_readout, with_readout

    rng = np.random.default_rng(0)
    lat = rng.normal(0.3, 0.05, (400, 6)).astype(np.float32)  # small raw scale: the ridge must not care
    mix = rng.normal(size=(6, 2))
    prop = np.c_[lat @ mix + 1.0, np.full(400, 7.0)]  # one varying-by-the-latent pair, one constant dim
    w = fit_readout(lat, prop)
    assert w.shape == (7, 2)  # d + 1 rows; the constant dim dropped
    out = with_readout(lat, w)
    target = (prop[:, :2] - prop[:, :2].mean(0)) / prop[:, :2].std(0)
    assert out.shape == (400, 8) and np.allclose(out[:, :6], lat)
    r2 = 1 - ((out[:, 6:] - target) ** 2).mean(0) / target.var(0)
    assert (r2 > 0.99).all()
    t = with_readout(torch.from_numpy(lat), w)
    np.testing.assert_allclose(t.numpy(), out, atol=1e-5)
    assert with_readout(lat, None) is lat


def test_a_proprio_readout_planner_plans_the_readout_too_and_round_trips(setup, tmp_path):
    root, path, cache, wm, _ = setup
    cfg = dataclasses.replace(TINY, proprio_readout="append", steps=10, goal_conditioned=False)
    metrics = train_ldp(wm, path, cache, cfg, tmp_path / "pr", progress=False)
    assert metrics["latent_dim"] == 16 + 4  # the dots' proprio (x, y, vx, vy) read out beside the 16 pooled dims
    agent = LDPAgent.load(tmp_path / "pr", wm, seed=2)
    z0 = _z(wm, 0)
    assert agent.features(z0).shape == (20,) and agent.plan_latents(z0).shape == (TINY.horizon, 20)
    agent.reset(2)
    first = agent.act(z0)
    again = LDPAgent.load(tmp_path / "pr", wm, seed=2)
    np.testing.assert_array_equal(again.act(z0), first)
    state = torch.load(tmp_path / "pr" / "ldp.pt", weights_only=True)
    del state["readout"]
    torch.save(state, tmp_path / "pr" / "ldp.pt")
    with pytest.raises(CheckpointError, match="proprio readout"):
        LDPAgent.load(tmp_path / "pr", wm)


def test_the_metric_readout_adds_the_predicted_proprio_to_distances():
    from agents.ldp_data import fit_metric, with_metric

    rng = np.random.default_rng(1)
    s = rng.normal(size=(500, 5))
    prop = np.c_[s[:, :2] @ rng.normal(size=(2, 3)), np.zeros(500)]  # the last dim is constant
    t = fit_metric(s, prop)
    assert t.shape == (5, 5) and np.allclose(t, t.T, atol=1e-5)
    assert (np.linalg.eigvalsh(t) >= 1 - 1e-5).all()  # never shrinks a direction
    # distances gain only along the two proprio-predictive latent dims
    e = np.eye(5, dtype=np.float32)
    stretched = np.linalg.norm(with_metric(e, t), axis=1)
    assert (stretched[2:] < 1.0 + 1e-3).all() and (stretched[:2] > 1.1).all()
    np.testing.assert_allclose(with_metric(torch.from_numpy(e), t).numpy(), with_metric(e, t), atol=1e-6)
    assert with_metric(e, None) is e


def test_a_metric_readout_planner_keeps_the_latent_width_and_round_trips(setup, tmp_path):
    root, path, cache, wm, _ = setup
    cfg = dataclasses.replace(TINY, proprio_readout="metric", steps=10, goal_conditioned=False)
    metrics = train_ldp(wm, path, cache, cfg, tmp_path / "pm", progress=False)
    assert metrics["latent_dim"] == 16
    agent = LDPAgent.load(tmp_path / "pm", wm, seed=2)
    z0 = _z(wm, 0)
    plain = agent.latent_norm(z0.mean(-2))
    np.testing.assert_allclose(agent.features(z0).numpy(), plain.numpy() @ agent.readout, atol=1e-5)
    first = agent.act(z0)
    np.testing.assert_array_equal(LDPAgent.load(tmp_path / "pm", wm, seed=2).act(z0), first)
    # Data rebuilt with the planner's own scaling and map (retrieval, held-out losses) is its features.
    again = build_ldp_data(wm, path, cache, agent.dims, TINY.horizon, norms=(agent.latent_norm, None),
                           proprio_readout="metric", readout=agent.readout)
    with OfflineDataset(path) as ds, EmbeddingCache(cache) as ec:
        ep = ds.episode(0, keys=("proprio",))
        z = wm.encode_tokens(torch.from_numpy(ec.tokens(ds.names[0])), ep["proprio"])
    np.testing.assert_allclose(again.latents[:len(z)], agent.features(z).numpy(), atol=1e-4)
    with pytest.raises(ValueError, match="proprio_readout"):
        LDPConfig(proprio_readout="stretch")
