"""denoising_losses: the training estimator on any dataset, under the planner's own scaling."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import build_ldp_with_heldout

from agents.diffusion import InverseDynamics, LatentPlanner
from agents.ldp import LDPAgent, LDPConfig
from agents.ldp_data import build_ldp_data
from agents.ldp_heldout import denoising_losses
from tcwm_gym.world_model import load_world_model

CFG = LDPConfig(horizon=4, execute=2, diffusion_steps=10, planner_hidden=32, planner_depth=1, idm_hidden=32,
                idm_depth=1, steps=150, batch_size=32, lr=3e-3)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A tiny TC-WM on 5 dot episodes, an LDP trained on them, and 3 episodes of another seed."""
    root = tmp_path_factory.mktemp("ldp_heldout")
    ckpt, path, ldp, other = build_ldp_with_heldout(root, CFG)
    return ldp.parent, load_world_model(ckpt), path, other


def test_losses_are_deterministic_under_the_seed_and_count_every_window(trained):
    root, wm, path, _ = trained
    agent = LDPAgent.load(root / "ldp", wm)
    a = denoising_losses(agent, path, draws=2, seed=0)
    assert a == denoising_losses(agent, path, draws=2, seed=0)
    b = denoising_losses(agent, path, draws=2, seed=1)
    assert b["planner_loss"] != a["planner_loss"]
    assert a["windows"] == 5 * (24 - wm.frameskip) and a["pairs"] == a["windows"] and a["episodes"] == 5
    assert 0 < a["planner_loss"] < 5 and 0 < a["idm_loss"] < 5


def test_held_out_data_is_scaled_with_the_planners_statistics(trained):
    root, wm, _, other = trained
    agent = LDPAgent.load(root / "ldp", wm)
    own = build_ldp_data(wm, other, None, agent.dims, CFG.horizon)  # refits on the held-out episodes
    kept = build_ldp_data(wm, other, None, agent.dims, CFG.horizon, norms=(agent.latent_norm, None))
    raw = own.latent_norm.inverse(own.latents)
    assert not np.allclose(own.latents, kept.latents)
    np.testing.assert_allclose(kept.latents, agent.latent_norm(raw), rtol=1e-4, atol=1e-4)
    assert kept.latent_norm is agent.latent_norm


def test_a_trained_planner_scores_below_an_untrained_one(trained):
    root, wm, path, _ = trained
    agent = LDPAgent.load(root / "ldp", wm)
    d = len(agent.dims)
    fresh = LDPAgent(wm, LatentPlanner(d, CFG.horizon, CFG.goal_conditioned, CFG.planner_hidden, CFG.planner_depth),
                     InverseDynamics(d, wm.frameskip * wm.action_dim, CFG.idm_hidden, CFG.idm_depth),
                     CFG, agent.latent_norm, agent.dims)
    got, base = denoising_losses(agent, path, seed=0), denoising_losses(fresh, path, seed=0)
    assert got["planner_loss"] < base["planner_loss"] and got["idm_loss"] < base["idm_loss"]
