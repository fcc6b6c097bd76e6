"""Tests of the Push-T scripted and mixed behaviour policies on the real simulator."""

from __future__ import annotations

import numpy as np
import pytest

from tcwm_gym.policies import make_policy, policy_names
from tcwm_gym.policies.base import RandomPolicy
from tcwm_gym.policies.pusht_scripted import PushTMixedPolicy, PushTScriptedPolicy
from tcwm_gym.tasks import task_spec
from tcwm_gym.tasks.pusht import PushTTask

STEPS = 80


@pytest.fixture(scope="module")
def task():
    t = PushTTask(image_size=32)
    yield t
    t.close()


def _episode(task: PushTTask, policy, seed: int, steps: int = STEPS) -> tuple[np.ndarray, ...]:
    """Run one episode; returns (actions, first state, last state)."""
    task.reset(seed=seed)
    policy.reset(task, np.random.default_rng(seed))
    first = task.get_state()
    actions = []
    for _ in range(steps):
        a = policy.act(task)
        actions.append(a)
        task.step(a)
    return np.array(actions), first, task.get_state()


def _goal_distance(task: PushTTask, state: np.ndarray) -> float:
    task.set_state(state)
    target = task.block_center_at(task.target_block_pose())
    return float(np.linalg.norm(task.block_center() - target))


def test_registry_and_default_policy():
    assert task_spec("pusht").default_policy == "mixed"
    assert {"scripted", "mixed"} <= set(policy_names("pusht"))
    scripted = make_policy("pusht", "scripted", noise=0.2)
    assert isinstance(scripted, PushTScriptedPolicy) and scripted.noise == 0.2
    assert isinstance(make_policy("pusht", "mixed"), PushTMixedPolicy)
    with pytest.raises(ValueError, match="pusht"):
        PushTScriptedPolicy(task="wall")
    with pytest.raises(ValueError, match="noise"):
        PushTScriptedPolicy(noise=-1.0)
    with pytest.raises(ValueError, match="p_scripted"):
        PushTMixedPolicy(p_scripted=1.5)


def test_actions_are_normalised(task):
    actions, _, _ = _episode(task, PushTScriptedPolicy(task="pusht", noise=0.3), seed=0, steps=20)
    assert actions.shape == (20, 2) and actions.dtype == np.float32
    assert np.all(np.abs(actions) <= 1.0)


def test_scripted_moves_the_block_towards_the_goal(task):
    policy = PushTScriptedPolicy(task="pusht", noise=0.05)
    moved, start, end = [], [], []
    for seed in range(3):
        _, first, last = _episode(task, policy, seed)
        moved.append(np.linalg.norm(last[2:4] - first[2:4]))
        start.append(_goal_distance(task, first))
        end.append(_goal_distance(task, last))
    assert np.mean(moved) > 30.0, moved
    assert np.mean(end) < 0.6 * np.mean(start), (start, end)


def test_scripted_is_deterministic_under_seed(task):
    policy = PushTScriptedPolicy(task="pusht", noise=0.1)
    a1, _, s1 = _episode(task, policy, seed=4, steps=30)
    a2, _, s2 = _episode(task, policy, seed=4, steps=30)
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(s1, s2)
    a3, _, _ = _episode(task, policy, seed=5, steps=30)
    assert not np.allclose(a1, a3)


def test_noise_free_policy_is_a_function_of_the_state(task):
    policy = PushTScriptedPolicy(task="pusht", noise=0.0)
    task.reset(seed=1)
    policy.reset(task, np.random.default_rng(0))
    first = policy.act(task)
    policy.reset(task, np.random.default_rng(99))
    np.testing.assert_array_equal(first, policy.act(task))


def test_mixed_chooses_per_episode_from_the_rng(task):
    policy = PushTMixedPolicy(task="pusht", noise=0.1, p_scripted=0.5)
    task.reset(seed=0)
    choices = []
    for seed in range(40):
        policy.reset(task, np.random.default_rng(seed))
        choices.append(policy.choice)
    assert set(choices) == {"scripted", "random"}
    assert 10 <= choices.count("scripted") <= 30
    again = []
    for seed in range(40):
        policy.reset(task, np.random.default_rng(seed))
        again.append(policy.choice)
    assert again == choices
    seed = choices.index("random")
    a_mixed, _, _ = _episode(task, policy, seed=seed, steps=5)
    rng = np.random.default_rng(seed)
    rng.random()  # the branch draw comes first
    rand = RandomPolicy()
    rand.reset(task, rng)
    np.testing.assert_array_equal(a_mixed, np.array([rand.act(task) for _ in range(5)]))


def test_mixed_extremes(task):
    only_scripted = PushTMixedPolicy(task="pusht", p_scripted=1.0)
    only_random = PushTMixedPolicy(task="pusht", p_scripted=0.0)
    for seed in range(5):
        only_scripted.reset(task, np.random.default_rng(seed))
        only_random.reset(task, np.random.default_rng(seed))
        assert only_scripted.choice == "scripted" and only_random.choice == "random"
