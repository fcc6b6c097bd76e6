"""CEM samples in the model's standardised action space, maps back to raw units and clips."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from agents.cem import ActionScale, CEMAgent, CEMConfig, CEMPlanner
from tcwm_gym.world_model import load_world_model


class Keep:
    """A cost that keeps every population it scores (raw units) and prefers actions near 0."""

    def __init__(self) -> None:
        self.batches: list[torch.Tensor] = []

    def __call__(self, a: torch.Tensor) -> torch.Tensor:
        self.batches.append(a.clone())
        return a.pow(2).sum((1, 2))


MEAN, STD = np.array([0.1, -0.2], np.float32), np.array([0.05, 0.15], np.float32)


def test_samples_have_the_data_std_and_mean_before_clipping():
    keep = Keep()
    planner = CEMPlanner(CEMConfig(samples=4000, topk=10, iterations=1, seed=0), scale=ActionScale(MEAN, STD))
    planner.optimize(keep, (3, 2))
    a = keep.batches[0]
    assert float(a.abs().max()) < 1.0  # > 5 sigma from either bound: nothing was clipped
    flat = a[1:].reshape(-1, 2).numpy()
    np.testing.assert_allclose(flat.std(0), STD, rtol=0.05)
    np.testing.assert_allclose(flat.mean(0), MEAN, atol=0.02)
    np.testing.assert_allclose(a[0].numpy(), np.broadcast_to(MEAN, (3, 2)), atol=1e-6)  # sample 0: the mean


def test_wide_data_std_is_clipped_to_the_action_box_and_refit_stays_feasible():
    keep = Keep()
    scale = ActionScale([0.5, -0.5], [0.9, 0.9])
    best, info = CEMPlanner(CEMConfig(samples=500, topk=20, iterations=3, seed=1), scale=scale).optimize(keep, (4, 2))
    first = keep.batches[0]
    assert float(first.abs().max()) == 1.0 and bool(((first == 1.0) | (first == -1.0)).any())
    assert float(best.abs().max()) <= 1.0
    # The refitted mean is the elites' mean of what was scored, so its raw image needs no clipping.
    torch.testing.assert_close(scale.to_norm(best), info["mean_norm"], rtol=1e-5, atol=1e-5)


def test_std_is_in_data_units_and_the_identity_scale_is_raw_sampling():
    scale = ActionScale(MEAN, STD)
    u = torch.tensor([[1.0, -1.0]])
    torch.testing.assert_close(scale.to_raw(u), torch.tensor([[0.15, -0.35]]))
    torch.testing.assert_close(scale.to_norm(scale.to_raw(u)), u)
    keep = Keep()
    CEMPlanner(CEMConfig(samples=3000, topk=10, iterations=1, init_std=0.2, seed=2)).optimize(keep, (2, 2))
    np.testing.assert_allclose(keep.batches[0][1:].reshape(-1, 2).std(0).numpy(), [0.2, 0.2], rtol=0.06)
    with pytest.raises(ValueError, match="std must be > 0"):
        ActionScale([0.0], [0.0])


def test_stop_callback_ends_the_search_and_sees_raw_means():
    keep, seen = Keep(), []
    scale = ActionScale(MEAN, STD)

    def stop(mean: torch.Tensor) -> bool:
        seen.append(mean.clone())
        return len(seen) == 2

    best, info = CEMPlanner(CEMConfig(samples=50, topk=5, iterations=6), scale=scale).optimize(keep, (2, 2), stop=stop)
    assert info["stopped"] and info["iterations"] == 2 and len(keep.batches) == 2 and len(info["costs"]) == 2
    torch.testing.assert_close(seen[-1], best)
    _, info = CEMPlanner(CEMConfig(samples=50, topk=5, iterations=3), scale=scale).optimize(Keep(), (2, 2))
    assert not info["stopped"] and info["iterations"] == 3


def test_agent_samples_in_the_checkpoints_action_norm(wall_checkpoint):
    wm = load_world_model(wall_checkpoint[0])
    agent = CEMAgent(wm, CEMConfig(samples=8, topk=2, iterations=1))
    fs = wm.frameskip
    np.testing.assert_allclose(agent.planner.scale.std.numpy(), np.tile(wm.action_norm.std, fs))
    np.testing.assert_allclose(agent.planner.scale.mean.numpy(), np.tile(wm.action_norm.mean, fs))
    # The warm start pads with zeros in standardised units: the data mean, as DINO-WM pads.
    padded = CEMPlanner.shift(torch.ones(3, 2 * fs), 2)
    torch.testing.assert_close(agent.planner.scale.to_raw(padded[-1]),
                               torch.as_tensor(np.tile(wm.action_norm.mean, fs)).clamp(-1, 1))
