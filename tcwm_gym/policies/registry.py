"""Look up behaviour policies by name, per task."""

from __future__ import annotations

import importlib
from typing import Any

from tcwm_gym.policies.base import Policy, RandomPolicy

__all__ = ["make_policy", "policy_names"]

# (task, policy name) -> "module:factory". "random" works for every task.
_POLICIES: dict[tuple[str, str], str] = {
    ("pusht", "scripted"): "tcwm_gym.policies.pusht_scripted:PushTScriptedPolicy",
    ("pusht", "mixed"): "tcwm_gym.policies.pusht_scripted:PushTMixedPolicy",
    ("wall", "drift"): "tcwm_gym.policies.drift:DriftPolicy",
    ("pointmaze", "drift"): "tcwm_gym.policies.drift:DriftPolicy",
    ("lift", "scripted"): "tcwm_gym.policies.robosuite_scripted:LiftScriptedPolicy",
    ("can", "scripted"): "tcwm_gym.policies.robosuite_scripted:CanScriptedPolicy",
    ("square", "scripted"): "tcwm_gym.policies.robosuite_scripted:SquareScriptedPolicy",
    # The scripted demos pushed off course by bursts they correct (perturbed.py).
    ("lift", "recovery"): "tcwm_gym.policies.perturbed:recovery_policy",
    ("can", "recovery"): "tcwm_gym.policies.perturbed:recovery_policy",
    ("square", "recovery"): "tcwm_gym.policies.perturbed:recovery_policy",
    ("reacher", "expert"): "tcwm_gym.policies.dmc_expert:DMCExpertPolicy",
    ("cheetah", "expert"): "tcwm_gym.policies.dmc_expert:DMCExpertPolicy",
    ("hopper", "expert"): "tcwm_gym.policies.dmc_expert:DMCExpertPolicy",
}


# Random datasets hold each action for a few steps (as DINO-WM's random trajectories travel),
# so navigation data reaches doors and corridors instead of jittering in place.
_RANDOM_REPEAT: dict[str, int] = {"pointmaze": 4, "wall": 4}


def policy_names(task: str) -> list[str]:
    """Return the policy names available for ``task``."""
    return ["random"] + [p for (t, p) in _POLICIES if t == task]


def make_policy(task: str, name: str, **kwargs: Any) -> Policy:
    """Build the behaviour policy ``name`` for ``task``.

    Raises:
        ValueError: if the policy is not available for the task.
    """
    if name == "random":
        kwargs.setdefault("repeat", _RANDOM_REPEAT.get(task, 1))
        return RandomPolicy(**kwargs)
    key = (task, name)
    if key not in _POLICIES:
        raise ValueError(
            f"policy {name!r} is not available for task {task!r}; "
            f"choose one of: {', '.join(policy_names(task))}"
        )
    module, factory = _POLICIES[key].split(":")
    return getattr(importlib.import_module(module), factory)(task=task, **kwargs)
