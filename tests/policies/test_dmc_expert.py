"""Tests of the state-based SAC expert, its Gymnasium adapter and the return filter."""

from __future__ import annotations

import json
import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from tcwm_gym.policies import make_policy
from tcwm_gym.policies.dmc_expert import (
    EXPERT_DIR_ENV,
    DMCExpertPolicy,
    default_expert_path,
    return_filter,
    train_expert,
)
from tcwm_gym.policies.state_env import TaskStateEnv
from tcwm_gym.tasks import make_task


def test_return_filter_positive_median():
    # median 25 -> keep > 18.75
    np.testing.assert_array_equal(return_filter(np.array([10.0, 20, 30, 40])), [0, 1, 1, 1])


def test_return_filter_negative_median():
    # median -25 -> keep > -31.25 (1.25 x median, not 0.75 x)
    np.testing.assert_array_equal(return_filter(np.array([-10.0, -20, -30, -40])), [1, 1, 1, 0])


def test_return_filter_edge_cases():
    assert return_filter(np.array([])).shape == (0,)
    # median 0: keep the episodes that are not below it (else a mostly-zero policy keeps nothing)
    np.testing.assert_array_equal(return_filter(np.array([0.0, 0.0, 1.0])), [1, 1, 1])
    mask = return_filter([5.0, -5.0])
    assert mask.dtype == bool
    np.testing.assert_array_equal(mask, [True, False])
    np.testing.assert_array_equal(return_filter(np.array([-10.0, -20.0, -11.0])), [True, False, True])
    np.testing.assert_array_equal(return_filter(np.array([10.0, 100.0, 90.0, 80.0])), [False, True, True, True])
    np.testing.assert_array_equal(return_filter([4.0]), [True])  # 4 > 0.75 x 4


@pytest.mark.parametrize("name", ["reacher", "hopper"])
def test_state_env_passes_check_env(name):
    env = TaskStateEnv(name)
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == env.observation_space.shape


def test_state_env_truncates_and_is_seeded():
    env = TaskStateEnv("cheetah", max_steps=3)
    a = env.action_space.sample()
    obs0, _ = env.reset(seed=1)
    for i in range(3):
        _, r, terminated, truncated, _ = env.step(a)
        assert not terminated and truncated == (i == 2)
    np.testing.assert_array_equal(env.reset(seed=1)[0], obs0)
    assert not np.array_equal(env.reset(seed=2)[0], obs0)


@pytest.fixture(scope="module")
def tiny_expert(tmp_path_factory):
    out = tmp_path_factory.mktemp("experts") / "reacher_sac.zip"
    record = train_expert("reacher", 300, seed=0, out_path=out, progress=False,
                          learning_starts=100, eval_episodes=1)
    return out, record


def test_train_expert_writes_zip_and_json(tiny_expert):
    out, record = tiny_expert
    assert out.is_file() and out.stat().st_size < 5 * 2**20
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta == record
    assert meta["task"] == "reacher" and meta["steps"] == 300 and meta["seed"] == 0
    for key in ("eval_return_mean", "eval_return_std", "sb3_version"):
        assert key in meta
    assert not list(out.parent.glob(".*tmp*"))  # atomic write left no temp file


def test_expert_policy_acts_in_bounds(tiny_expert):
    out, _ = tiny_expert
    task = make_task("reacher", image_size=32)
    policy = DMCExpertPolicy(task="reacher", noise=0.5, expert_path=str(out))
    actions = []
    for _ in range(2):
        task.reset(seed=0)
        policy.reset(task, np.random.default_rng(0))
        episode = []
        for _ in range(20):
            episode.append(policy.act(task))
            task.step(episode[-1])
        actions.append(np.stack(episode))
    acts = actions[0]
    assert acts.dtype == np.float32 and acts.shape == (20, 2)
    assert np.all(acts >= -1) and np.all(acts <= 1)
    np.testing.assert_array_equal(actions[0], actions[1])  # seeded noise


def test_expert_noise_zero_is_deterministic_sac_action(tiny_expert):
    out, _ = tiny_expert
    task = make_task("reacher", image_size=32)
    task.reset(seed=3)
    policy = DMCExpertPolicy(task=task, noise=0.0, expert_path=str(out))
    policy.reset(task, np.random.default_rng(0))
    expected, _ = policy.model.predict(task.proprio(), deterministic=True)
    np.testing.assert_allclose(policy.act(task), expected, atol=1e-6)


def test_registry_finds_expert_via_env_dir(tiny_expert, monkeypatch):
    out, _ = tiny_expert
    monkeypatch.setenv(EXPERT_DIR_ENV, str(out.parent))
    assert default_expert_path("reacher") == out
    policy = make_policy("reacher", "expert", noise=0.1)
    assert isinstance(policy, DMCExpertPolicy) and policy.path == out


def test_expert_of_wrong_task_is_rejected(tiny_expert):
    out, _ = tiny_expert
    with pytest.raises(ValueError, match="retrain"):
        DMCExpertPolicy(task="cheetah", expert_path=str(out))


def test_missing_expert_message(tmp_path, monkeypatch):
    monkeypatch.setenv(EXPERT_DIR_ENV, str(tmp_path))
    path = tmp_path / "hopper_sac.zip"
    expected = (
        f"no SAC expert for hopper at {path}; train one with "
        "`python -m tcwm_gym.policies.dmc_expert hopper --steps N`"
    )
    with pytest.raises(FileNotFoundError) as err:
        DMCExpertPolicy(task="hopper")
    assert str(err.value) == expected


def test_negative_noise_rejected(tiny_expert):
    with pytest.raises(ValueError, match="noise"):
        DMCExpertPolicy(task="reacher", noise=-0.1, expert_path=str(tiny_expert[0]))
