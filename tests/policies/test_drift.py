"""The drifting random walk for Wall and PointMaze."""

from __future__ import annotations

import numpy as np
import pytest

from tcwm_gym.policies import make_policy, policy_names
from tcwm_gym.policies.drift import DriftPolicy
from tcwm_gym.tasks import make_task


@pytest.fixture(scope="module")
def wall():
    t = make_task("wall", image_size=16)
    t.reset(seed=0)
    return t


def _actions(pol, task, n, seed):
    pol.reset(task, np.random.default_rng(seed))
    return np.stack([pol.act(task) for _ in range(n)])


def test_headings_persist_within_a_segment_and_change_between(wall):
    pol = DriftPolicy(task="wall", segment=10, angle_noise=0.05, p_random=0.0)
    a = _actions(pol, wall, 40, seed=3)
    assert a.shape == (40, 2) and a.dtype == np.float32 and np.all(np.abs(a) <= 1.0)
    ang = np.arctan2(a[:, 1], a[:, 0])
    within = np.abs(np.angle(np.exp(1j * (ang[1:10] - ang[0]))))
    assert within.max() < 0.3
    seg_means = [np.angle(np.exp(1j * ang[k:k + 10]).mean()) for k in range(0, 40, 10)]
    assert np.ptp(np.unwrap(seg_means)) > 0.3  # re-drawn headings differ
    speeds = np.linalg.norm(a, axis=1)
    assert np.allclose(speeds[:10], speeds[0]) and 0.5 <= speeds.min() and speeds.max() <= 1.0


def test_episode_branch_is_reproducible_and_mixes_random_walks(wall):
    pol = DriftPolicy(task="wall", p_random=0.5)
    choices = []
    for seed in range(40):
        a = _actions(pol, wall, 8, seed)
        choices.append(pol.choice)
        assert np.array_equal(a, _actions(pol, wall, 8, seed))
    assert 8 < choices.count("random") < 32


def test_registered_for_navigation_only():
    assert "drift" in policy_names("wall") and "drift" in policy_names("pointmaze")
    assert isinstance(make_policy("wall", "drift"), DriftPolicy)
    with pytest.raises(ValueError, match="not available"):
        make_policy("reacher", "drift")
    with pytest.raises(ValueError, match="use --policy random"):
        DriftPolicy(task="pusht")
    with pytest.raises(ValueError, match="segment >= 1"):
        DriftPolicy(task="wall", segment=0)
