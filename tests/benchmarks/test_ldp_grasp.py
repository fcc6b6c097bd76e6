"""The grasp diagnostic: first closing command, the closing test of decoded chunks, per-frame measures."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import write_dot_dataset

from agents.ldp import LDPAgent, LDPConfig, train_ldp
from benchmarks import ldp_grasp
from tcwm_gym.data.embed import embed_dataset
from tcwm_gym.encoders import load_encoder
from tcwm_gym.world_model import load_world_model
from tcwm_gym.world_model.train import TrainConfig, train

SMALL = dict(num_hist=2, frameskip=2, d_z=16, d_s=4, pred_depth=1, pred_heads=2, pred_mlp_dim=32,
             proprio_emb_dim=4, action_emb_dim=4)
TINY = LDPConfig(horizon=4, execute=2, diffusion_steps=6, planner_hidden=32, planner_depth=1, idm_hidden=32,
                 idm_depth=1, steps=20, batch_size=16, lr=2e-3)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("grasp")
    path = write_dot_dataset(root / "dots.h5", episodes=3, length=20, size=16)
    cache = embed_dataset(path, load_encoder("random", dim=24, grid=2, input_size=16, seed=0), progress=False)
    train(TrainConfig(dataset=str(path), cache=str(cache), out=str(root / "run"), steps=2, batch_size=8,
                      val_batches=1, vis_steps=0), SMALL, progress=False)
    wm = load_world_model(root / "run" / "best.safetensors")
    train_ldp(wm, path, cache, TINY, root / "ldp", progress=False)
    return root, path, wm


def test_first_close_is_the_first_positive_gripper_command():
    acts = np.zeros((12, 3), np.float32)
    acts[:, -1] = -1.0
    assert ldp_grasp.first_close(acts) is None
    acts[7:, -1] = 1.0
    acts[3, 0] = 5.0  # another dim never counts
    assert ldp_grasp.first_close(acts) == 7


def test_a_chunk_closes_when_any_of_its_env_steps_commands_a_close():
    chunk = -torch.ones(3, 2, 2 * 2)  # 3 chunks of 2 model steps, frameskip 2, action dim 2
    chunk[1, 1, 3] = 0.4  # the last env step of chunk 1 closes
    chunk[2, 0, 0] = 0.9  # a non-gripper dim of chunk 2
    np.testing.assert_array_equal(ldp_grasp._closes(chunk, 2, 2).numpy(), [False, True, False])


def _demo(tiny, seed: int):
    """The tiny planner (8 plans) and a 20-frame demo of random frames that closes at env step 10."""
    root, _, wm = tiny
    agent = LDPAgent.load(root / "ldp", wm, seed=0, plan_samples=8)
    frames = np.random.default_rng(seed).integers(0, 255, (20, 16, 16, 3), dtype=np.uint8)
    z = wm.encode(frames, np.zeros((20, 4), np.float32))
    acts = -np.ones((20, 2), np.float32)
    acts[10:, -1] = 1.0  # H_a = 2 model steps = 4 env steps
    return agent, z, acts


def test_grasp_stats_measure_the_demo_and_are_shares(tiny):
    agent, z, acts = _demo(tiny, 0)
    at = ldp_grasp.grasp_stats(agent, z, acts, 10, idm_draws=4)
    before = ldp_grasp.grasp_stats(agent, z, acts, 5, idm_draws=4)
    assert at["demo_closing"] == 1.0 and before["demo_closing"] == 0.0  # steps 5..8 hold no close
    for s in (at, before):
        assert set(s) == {"plans_closing", "medoid_closing", "idm_closing", "demo_closing"}
        assert all(0.0 <= v <= 1.0 for v in s.values())
        assert s["plans_closing"] * 8 == round(s["plans_closing"] * 8)  # a share of the 8 plans
    agent.reset(3)
    again = ldp_grasp.grasp_stats(agent, z, acts, 10, idm_draws=4)
    agent.reset(3)
    assert ldp_grasp.grasp_stats(agent, z, acts, 10, idm_draws=4) == again  # deterministic under a seed


def test_a_task_without_a_gripper_is_refused(tiny):
    root, path, wm = tiny
    with pytest.raises(ValueError, match="no gripper command"):
        ldp_grasp.run(root / "ldp", root / "run" / "best.safetensors", path, demos=1)


def test_the_opening_is_the_two_finger_joints_difference():
    from tcwm_gym.tasks.robosuite_base import PROPRIO_DIM, PROPRIO_KEYS

    prop = np.zeros((2, PROPRIO_DIM), np.float32)
    start = sum(n for k, n in PROPRIO_KEYS[:[k for k, _ in PROPRIO_KEYS].index("robot0_gripper_qpos")])
    prop[:, start:start + 2] = [[0.04, -0.04], [0.01, -0.02]]
    np.testing.assert_allclose(ldp_grasp.opening(prop), [0.08, 0.03], atol=1e-6)


def test_fit_opening_recovers_a_linear_opening_and_the_median_grasp_drop():
    rng = np.random.default_rng(0)
    w_true = rng.normal(size=5)
    feats = [rng.normal(size=(30, 5)) for _ in range(3)]
    opens = [f @ w_true + 0.3 for f in feats]
    w, b, drop = ldp_grasp.fit_opening(feats, opens, drop_steps=4, closes=[3, 10, 20], ridge=1e-8)
    np.testing.assert_allclose(w, w_true, atol=1e-4)
    assert b == pytest.approx(0.3, abs=1e-4)
    drops = [o[c] - o[c + 4] for o, c in zip(opens, [3, 10, 20])]
    assert drop == pytest.approx(float(np.median(drops)))


def test_the_latent_test_and_the_idm_agreement_follow_the_threshold(tiny):
    agent, z, acts = _demo(tiny, 1)
    d = len(agent.latent_norm.mean)
    agent.reset(0)
    never = ldp_grasp.grasp_stats(agent, z, acts, 10, idm_draws=4, opening_map=(np.zeros(d), 0.0, 1.0))
    agent.reset(0)
    always = ldp_grasp.grasp_stats(agent, z, acts, 10, idm_draws=4, opening_map=(np.zeros(d), 0.0, -1.0))
    assert never["plans_closing"] == always["plans_closing"]  # the same draws under the same seed
    assert (never["latent_closing"], never["own_latent_closing"]) == (0.0, 0.0)
    assert (always["latent_closing"], always["own_latent_closing"]) == (1.0, 1.0)
    assert never["idm_agrees"] == pytest.approx(1 - never["plans_closing"])
    assert always["idm_agrees"] == pytest.approx(always["plans_closing"])
