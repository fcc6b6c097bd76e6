"""Behaviour policies for offline data collection."""

from tcwm_gym.policies.base import Policy, RandomPolicy
from tcwm_gym.policies.registry import make_policy, policy_names

__all__ = ["Policy", "RandomPolicy", "make_policy", "policy_names"]
