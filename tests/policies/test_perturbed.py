"""Tests of the perturbed demonstrators (bursts the scripted controller recovers from)."""

from __future__ import annotations

import numpy as np
import pytest

from tcwm_gym.policies import make_policy, policy_names
from tcwm_gym.policies.perturbed import PerturbedPolicy
from tcwm_gym.policies.robosuite_scripted import LiftScriptedPolicy


def _run(policy, stub, steps: int, seed: int = 0, rng: np.random.Generator | None = None):
    policy.reset(stub, rng if rng is not None else np.random.default_rng(seed))
    actions, phases = [], []
    for _ in range(steps):
        a = policy.act(stub)
        actions.append(a)
        phases.append(policy.base.phase if isinstance(policy, PerturbedPolicy) else policy.phase)
        stub.apply(a)
    return np.array(actions), phases


def test_recovery_is_registered_for_robosuite_tasks():
    for task in ("lift", "can", "square"):
        assert "recovery" in policy_names(task)
    policy = make_policy("lift", "recovery", noise=0.0, burst_prob=0.5)
    assert isinstance(policy, PerturbedPolicy) and policy.burst_prob == 0.5
    assert policy.base.noise == 0.0 and policy.base.regrasp  # kwargs split between the two
    assert not make_policy("lift", "scripted").regrasp  # the default demos are unchanged


def test_no_bursts_reproduces_the_base_policy(kinematic_stub):
    # The wrapped policy draws from the first child of the episode's stream.
    plain, _ = _run(LiftScriptedPolicy(task="lift", noise=0.05), kinematic_stub(), 60,
                    rng=np.random.default_rng(0).spawn(2)[0])
    wrapped, _ = _run(PerturbedPolicy(LiftScriptedPolicy(task="lift", noise=0.05), burst_prob=0.0),
                      kinematic_stub(), 60)
    np.testing.assert_array_equal(plain, wrapped)


def test_bursts_are_seeded_bounded_and_only_before_the_grasp(kinematic_stub):
    def make():
        return PerturbedPolicy(LiftScriptedPolicy(task="lift", noise=0.0), burst_prob=0.3,
                               burst_steps=(3, 3), burst_scale=(0.5, 0.5))

    ref, _ = _run(PerturbedPolicy(LiftScriptedPolicy(task="lift", noise=0.0), burst_prob=0.0), kinematic_stub(), 40)
    a1, phases = _run(make(), kinematic_stub(), 150, seed=3)
    a2, _ = _run(make(), kinematic_stub(), 150, seed=3)
    a3, _ = _run(make(), kinematic_stub(), 150, seed=4)
    np.testing.assert_array_equal(a1, a2)  # same episode seed, same perturbations
    assert not np.array_equal(a1, a3)
    assert np.all(np.abs(a1) <= 1.0) and a1.dtype == np.float32
    assert not np.array_equal(a1[:40], ref)  # bursts changed the approach
    assert "lift" in phases  # and the controller still got to the cube and lifted it
    policy = make()
    policy.reset(kinematic_stub(), np.random.default_rng(3))
    assert policy.bursts == 0
    stub = kinematic_stub()
    policy.reset(stub, np.random.default_rng(3))
    for _ in range(150):
        base_phase = policy.base.phase
        left_before = policy._left
        a = policy.act(stub)
        if base_phase not in policy.phases:
            assert policy._left == 0  # no burst while holding the cube
        elif policy._left < left_before or (left_before == 0 and policy._left > 0):
            # inside a burst the position offset has the drawn magnitude (before clipping)
            assert np.linalg.norm(policy._offset) == pytest.approx(0.5)
        stub.apply(a)
    assert policy.bursts > 0


def test_regrasp_after_a_missed_grasp(kinematic_stub):
    # A stub whose fingers never hold the cube: the default demonstrator lifts nothing forever,
    # the re-grasping one goes back to the approach.
    _, plain = _run(LiftScriptedPolicy(task="lift", noise=0.0), kinematic_stub(sticky=False), 200)
    assert plain[-1] == "lift" and "approach" not in plain[plain.index("lift"):]
    policy = LiftScriptedPolicy(task="lift", noise=0.0)
    policy.regrasp = True
    _, phases = _run(policy, kinematic_stub(sticky=False), 200)
    first_lift = phases.index("lift")
    assert "approach" in phases[first_lift:]
    # with a cube that follows, re-grasping never triggers
    _, held = _run(policy, kinematic_stub(), 150)
    assert "approach" not in held[held.index("lift"):]


@pytest.mark.parametrize("kwargs, match", [
    ({"burst_prob": 1.5}, "burst_prob"),
    ({"burst_steps": (0, 3)}, "burst_steps"),
    ({"burst_steps": (5, 3)}, "burst_steps"),
    ({"burst_scale": (0.5, 0.1)}, "burst_scale"),
    ({"position_dims": 0}, "position_dims"),
])
def test_invalid_settings_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PerturbedPolicy(LiftScriptedPolicy(task="lift"), **kwargs)


def test_a_policy_without_phases_is_refused():
    with pytest.raises(TypeError, match="phase"):
        PerturbedPolicy(make_policy("lift", "random"))


@pytest.mark.slow
def test_recovery_episode_succeeds_in_robosuite(robosuite_episode):
    """A perturbed Lift demonstration with bursts still reaches robosuite's success test."""
    policy = make_policy("lift", "recovery")
    terminated, success = robosuite_episode("lift", policy)
    assert policy.bursts > 0 and terminated and success
