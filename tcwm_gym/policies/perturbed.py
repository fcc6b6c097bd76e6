"""Demonstrations with perturbations and recoveries (``--policy recovery``).

A scripted demonstrator only ever visits states near its own nominal path, so an imitation
planner trained on it has never seen how to come back from a hand that drifted off the cube.
:class:`PerturbedPolicy` wraps a closed-loop scripted policy and, now and then, pushes its arm
off course with a *burst*: a constant random offset added to the position actions for a few
steps (white per-step noise averages out; a burst moves the hand by centimetres). The wrapped
controller then brings the hand back, so the dataset holds recovery segments next to the nominal
motion. The recorded action is the executed one (perturbation included), as an inverse-dynamics
model needs, and only successful episodes are kept, as for the scripted demos.

Bursts are drawn only in the phases named by ``phases`` (by default the approach and descent,
before the grasp, where the imitation planner's failures are), from the episode's ``rng`` alone,
so a dataset is reproducible.

Example:
    >>> from tcwm_gym.policies import make_policy
    >>> policy = make_policy("lift", "recovery")
    >>> policy.base.regrasp, policy.burst_prob
    (True, 0.1)
"""

from __future__ import annotations

import numpy as np

from tcwm_gym.policies.base import Policy

__all__ = ["PerturbedPolicy", "recovery_policy"]


class PerturbedPolicy(Policy):
    """A scripted policy whose arm is pushed off course by random bursts it then corrects.

    Args:
        base: the wrapped policy; it must expose its current ``phase`` (the robosuite and
            Push-T scripted demonstrators do).
        burst_prob: probability per step, outside a burst and in an allowed phase, of starting one.
        burst_steps: inclusive range of a burst's length in steps.
        burst_scale: inclusive range of the burst's magnitude, in action units (the L2 norm of
            the offset added to the position actions).
        position_dims: how many leading action dims are positions (the offset's space).
        phases: the base policy's phases in which bursts may start and continue.
    """

    name = "recovery"

    def __init__(self, base: Policy, burst_prob: float = 0.1, burst_steps: tuple[int, int] = (4, 10),
                 burst_scale: tuple[float, float] = (0.3, 0.7), position_dims: int = 3,
                 phases: tuple[str, ...] = ("approach", "descend")) -> None:
        if not 0.0 <= burst_prob <= 1.0:
            raise ValueError(f"burst_prob must be in [0, 1], got {burst_prob}")
        lo, hi = burst_steps
        if not 1 <= lo <= hi:
            raise ValueError(f"burst_steps must satisfy 1 <= low <= high, got {burst_steps}")
        if not 0.0 <= burst_scale[0] <= burst_scale[1]:
            raise ValueError(f"burst_scale must satisfy 0 <= low <= high, got {burst_scale}")
        if position_dims < 1:
            raise ValueError(f"position_dims must be >= 1, got {position_dims}")
        if not hasattr(base, "phase"):
            raise TypeError(f"{type(base).__name__} has no `phase`; wrap a phased scripted policy")
        self.base = base
        self.burst_prob = float(burst_prob)
        self.burst_steps = (int(lo), int(hi))
        self.burst_scale = (float(burst_scale[0]), float(burst_scale[1]))
        self.position_dims = int(position_dims)
        self.phases = tuple(phases)
        self._rng = np.random.default_rng(0)
        self._left = 0  # steps left in the current burst
        self._offset = np.zeros(self.position_dims)
        self.bursts = 0  # bursts started this episode (for statistics and tests)

    def reset(self, task, rng: np.random.Generator) -> None:  # type: ignore[override]
        # The base draws from its own child stream, so adding bursts never reshuffles its choices.
        base_rng, self._rng = rng.spawn(2)
        self.base.reset(task, base_rng)
        self._left = 0
        self.bursts = 0

    def _maybe_start(self) -> None:
        if self._rng.random() >= self.burst_prob:
            return
        direction = self._rng.normal(size=self.position_dims)
        direction /= max(np.linalg.norm(direction), 1e-12)
        self._offset = direction * self._rng.uniform(*self.burst_scale)
        self._left = int(self._rng.integers(self.burst_steps[0], self.burst_steps[1] + 1))
        self.bursts += 1

    def act(self, task) -> np.ndarray:  # type: ignore[override]
        action = np.array(self.base.act(task), dtype=np.float32)
        if self.base.phase not in self.phases:  # e.g. holding the object: a burst would only drop it
            self._left = 0
            return action
        if self._left == 0:
            self._maybe_start()
        if self._left > 0:
            action[: self.position_dims] += self._offset.astype(np.float32)
            self._left -= 1
        return np.clip(action, -1.0, 1.0).astype(np.float32)

    def accept(self, episode_return: float, success: bool | None) -> bool:
        return self.base.accept(episode_return, success)

    def dataset_filter(self, returns: np.ndarray) -> np.ndarray | None:
        return self.base.dataset_filter(returns)


def recovery_policy(task: str, **kwargs) -> PerturbedPolicy:
    """The task's scripted demonstrator, perturbed by bursts, re-grasping after a missed grasp.

    Re-grasping is switched on where the demonstrator has it as an option (Lift); Square's
    demonstrator always recovers from a missed grasp, Can's never does.

    Keyword arguments of :class:`PerturbedPolicy` are taken from ``kwargs``; the rest (e.g.
    ``noise``) go to the scripted policy.
    """
    from tcwm_gym.policies.registry import make_policy

    own = {k: kwargs.pop(k) for k in ("burst_prob", "burst_steps", "burst_scale", "position_dims", "phases")
           if k in kwargs}
    base = make_policy(task, "scripted", **kwargs)
    if hasattr(base, "regrasp"):
        base.regrasp = True  # a burst can knock the object; start over instead of lifting nothing
    return PerturbedPolicy(base, **own)
