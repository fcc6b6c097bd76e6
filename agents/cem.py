"""Cross-entropy-method MPC in a world model's latent space (DINO-WM protocol, paper App. A.2).

:class:`CEMPlanner` is a generic optimiser of action sequences ``(K, dA)`` in ``[-1, 1]``:
each iteration samples ``samples`` sequences from ``N(mean, std)`` (sample 0 is the mean
itself, as in DINO-WM), scores all of them in one batched call of the cost function, and
refits ``mean`` / ``std`` on the ``topk`` elites. :func:`latent_goal_cost` turns a world model
and a goal latent into such a cost (MSE of the last predicted latent to the goal), and
:class:`CEMAgent` runs the receding-horizon loop: plan ``horizon`` model steps, execute the
first ``execute`` of them (``frameskip`` env steps each), replan from the new observation
with the previous plan shifted as the warm start.

The action space CEM searches is the model's: ``frameskip * action_dim`` env actions per
model step, as DINO-WM plans in the frameskip-concatenated space.

Example:
    >>> planner = CEMPlanner(CEMConfig(iterations=5))
    >>> target = torch.full((5, 2), 0.3)
    >>> best, info = planner.optimize(lambda a: ((a - target) ** 2).sum((1, 2)), (5, 2))
    >>> bool((best - target).abs().max() < 0.1)
    True
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import torch
from torch import Tensor

from agents.common import as_history, as_single, split_frameskip

__all__ = ["CEMConfig", "CEMPlanner", "latent_goal_cost", "CEMAgent", "CostFn"]

log = logging.getLogger(__name__)

CostFn = Callable[[Tensor], Tensor]
"""Batched cost: actions ``(N, K, dA)`` -> costs ``(N,)`` (lower is better)."""


@dataclass(frozen=True)
class CEMConfig:
    """Settings of the CEM planner and its MPC loop (defaults: DINO-WM's Maze/Wall configs)."""

    horizon: int = 5
    """Planning horizon K in model steps (each = frameskip env steps)."""
    samples: int = 300
    """Action sequences sampled per iteration (N)."""
    topk: int = 30
    """Elites the sampling distribution is refitted on."""
    iterations: int = 10
    """CEM iterations per plan (DINO-WM: 10 for Maze/Wall, 30 for Push-T)."""
    init_std: float = 1.0
    """Initial standard deviation of the sampling distribution, in the normalised action space [-1, 1]."""
    min_std: float = 0.05
    """Floor on the refitted standard deviation, so the search never collapses to a point."""
    execute: int = 5
    """Model steps of each plan executed before replanning (DINO-WM: 5 = 25 env steps at frameskip 5)."""
    alpha_proprio: float = 0.0
    """Weight of the proprio term of the cost (DINO-WM: 0 for Maze, 1 for Push-T/Wall)."""
    max_replans: int = 50
    """Bounded replanning budget per episode (DINO-WM's max_iter=null replans forever)."""
    seed: int = 0
    """Seed of the sampling noise."""
    device: str = "cpu"
    """Torch device of the sampled actions."""

    def __post_init__(self) -> None:
        for name in ("horizon", "samples", "topk", "iterations", "execute", "max_replans"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"CEMConfig.{name}={getattr(self, name)} must be >= 1")
        if self.topk > self.samples:
            raise ValueError(f"CEMConfig.topk={self.topk} exceeds samples={self.samples}; lower --topk")
        if self.execute > self.horizon:
            raise ValueError(f"CEMConfig.execute={self.execute} exceeds horizon={self.horizon}; lower --execute")
        if not 0.0 <= self.min_std <= self.init_std:
            raise ValueError(f"CEMConfig needs 0 <= min_std <= init_std, got {self.min_std} / {self.init_std}")
        if self.alpha_proprio < 0:
            raise ValueError(f"CEMConfig.alpha_proprio={self.alpha_proprio} must be >= 0")


class CEMPlanner:
    """Generic cross-entropy-method optimiser over action sequences in ``[-1, 1]``.

    Args:
        config: sampling settings (``samples``, ``topk``, ``iterations``, ``init_std``, ...).
        objective: default cost function used when :meth:`optimize` gets ``cost_fn=None``.
    """

    def __init__(self, config: CEMConfig = CEMConfig(), objective: CostFn | None = None) -> None:
        self.config = config
        self.objective = objective
        self.device = torch.device(config.device)
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(int(config.seed))

    def reseed(self, seed: int) -> None:
        """Restart the sampling noise from ``seed``."""
        self.generator.manual_seed(int(seed))

    @staticmethod
    def shift(plan: Any, steps: int) -> Tensor:
        """Warm start for the next plan: drop the ``steps`` executed steps, pad with zeros (the prior mean)."""
        plan = torch.as_tensor(plan, dtype=torch.float32)
        if not 0 <= steps <= plan.shape[0]:
            raise ValueError(f"cannot shift a plan of {plan.shape[0]} steps by {steps}")
        return torch.cat([plan[steps:], plan.new_zeros(steps, *plan.shape[1:])])

    @torch.no_grad()
    def optimize(self, cost_fn: CostFn | None, action_shape: tuple[int, int],
                 init_mean: Any = None) -> tuple[Tensor, dict[str, Any]]:
        """Minimise ``cost_fn`` over sequences of shape ``action_shape = (K, dA)``.

        Args:
            cost_fn: actions ``(N, K, dA)`` -> ``(N,)``, called once per iteration
                (``None``: the planner's ``objective``).
            action_shape: ``(K, dA)``.
            init_mean: initial mean ``(K, dA)`` (a shifted previous plan); zeros when ``None``.

        Returns:
            ``(mean (K, dA), info)``: the final mean of the sampling distribution (DINO-WM
            executes the mean) and ``{"cost", "costs", "iterations", "time_s", "std"}``, where
            ``cost`` is the lowest cost sampled in the last iteration and ``costs`` the
            per-iteration lowest costs.
        """
        cfg = self.config
        fn = cost_fn if cost_fn is not None else self.objective
        if fn is None:
            raise ValueError("no cost function: pass cost_fn or construct CEMPlanner(config, objective)")
        k, da = (int(x) for x in action_shape)
        t0 = time.perf_counter()
        if init_mean is None:
            mean = torch.zeros(k, da, device=self.device)
        else:
            mean = torch.as_tensor(init_mean, dtype=torch.float32, device=self.device).clamp(-1.0, 1.0)
            if mean.shape != (k, da):
                raise ValueError(f"init_mean has shape {tuple(mean.shape)}, expected action_shape {(k, da)}")
        std = torch.full((k, da), float(cfg.init_std), device=self.device)
        best_costs: list[float] = []
        for _ in range(cfg.iterations):
            noise = torch.randn((cfg.samples, k, da), generator=self.generator, device=self.device)
            actions = (mean + std * noise).clamp_(-1.0, 1.0)
            actions[0] = mean  # DINO-WM: the current mean is always a candidate
            cost = torch.as_tensor(fn(actions)).to(self.device, torch.float32).reshape(-1)
            if cost.shape[0] != cfg.samples:
                raise ValueError(f"cost_fn returned {tuple(cost.shape)} costs for {cfg.samples} samples; return (N,)")
            cost = torch.nan_to_num(cost, nan=float("inf"))  # a diverged rollout is never an elite
            elite_idx = torch.topk(cost, cfg.topk, largest=False).indices
            elites = actions[elite_idx]
            best_costs.append(float(cost[elite_idx[0]]))
            mean = elites.mean(0)
            std = elites.std(0, unbiased=cfg.topk > 1).clamp_(min=cfg.min_std)
        info = {"cost": best_costs[-1], "costs": best_costs, "iterations": cfg.iterations,
                "time_s": time.perf_counter() - t0, "std": float(std.mean())}
        return mean, info


def latent_goal_cost(wm: Any, z_hist: Tensor, z_goal: Tensor, alpha_proprio: float = 0.0,
                     goal_proprio: Any = None, a_hist: Any = None, rollout: Callable[..., Any] | None = None
                     ) -> CostFn:
    """DINO-WM's planning objective for a :class:`~tcwm_gym.world_model.TCWMWorldModel`.

    ``cost = mean over tokens and dims of (z_hat_K - z_goal)^2`` for the last predicted latent
    of every candidate, all ``N`` candidates rolled out in one ``wm.rollout`` call. With
    ``alpha_proprio > 0``: a tcwm model adds ``alpha * MSE`` of its proprio head's prediction
    to ``goal_proprio`` (both standardised by the model's proprio normaliser, so no dimension
    dominates by its units); a dinowm model compares the visual channels and adds ``alpha``
    times the MSE of the proprio-embedding channels (DINO-WM's ``objective_fn_last``).

    Args:
        wm: the world model.
        z_hist: observed latents ``(N_tok, d)``, ``(H0, N_tok, d)`` or ``(1, H0, N_tok, d)``.
        z_goal: goal latent ``(N_tok, d)`` or ``(1, N_tok, d)``.
        alpha_proprio: weight of the proprio term.
        goal_proprio: raw goal proprio ``(P,)`` (tcwm with ``alpha_proprio > 0``).
        a_hist: env actions between the history frames ``(H0 - 1, fs * A)`` when ``H0 > 1``.
        rollout: ``rollout(z_hist, actions, a_hist=..., return_proprio=...)`` used for the
            batched imagination, e.g. :meth:`TCWMPlanningEnv.imagine`; default ``wm.rollout``.
    """
    dev = wm.device
    rollout = rollout or wm.rollout
    zh, zg = as_history(z_hist, dev), as_single(z_goal, dev)
    if zh.shape[-2:] != zg.shape:
        raise ValueError(f"z_hist {tuple(zh.shape)} and z_goal {tuple(zg.shape)} must share (N, d)")
    ah = None if a_hist is None else torch.as_tensor(np.asarray(a_hist, np.float32), device=dev).reshape(
        1, zh.shape[1] - 1, -1)
    dinowm = wm.method == "dinowm"
    use_head = alpha_proprio > 0 and not dinowm
    if use_head:
        if wm.model.proprio_head is None:
            raise ValueError("alpha_proprio > 0 needs a model with a proprio head (tcwm with use_sdyn); "
                             "set alpha_proprio=0")
        if goal_proprio is None:
            raise ValueError("alpha_proprio > 0 needs goal_proprio (the goal's raw proprio vector)")
        gp = wm.proprio_norm(torch.as_tensor(np.asarray(goal_proprio, np.float32), device=dev).reshape(1, -1))

    def cost(actions: Tensor) -> Tensor:
        n = actions.shape[0]
        hist = zh.expand(n, *zh.shape[1:])
        ahn = None if ah is None else ah.expand(n, *ah.shape[1:])
        out = rollout(hist, actions, a_hist=ahn, return_proprio=use_head)
        z_last = (out[0] if use_head else out)[:, -1]
        if dinowm:
            vis, prop = wm.model.split_latent(z_last - zg)
            c = vis.pow(2).mean((1, 2))
            if alpha_proprio > 0:
                c = c + alpha_proprio * prop.pow(2).mean((1, 2))
            return c
        c = (z_last - zg).pow(2).mean((1, 2))
        if use_head:
            c = c + alpha_proprio * (wm.proprio_norm(out[1][:, -1]) - gp).pow(2).mean(1)
        return c

    return cost


class CEMAgent:
    """Receding-horizon CEM controller on a world model.

    The ``tcwm plan`` loop calls :meth:`env_actions` (or :meth:`act`) with the current and
    goal latents, executes what it returns, and calls again; the previous plan, shifted by
    the executed steps, warm-starts the next one. Each plan's wall time is kept in
    ``plan_times``.

    Args:
        wm: a :class:`~tcwm_gym.world_model.TCWMWorldModel`.
        config: CEM and MPC settings.
        rollout: the batched imagination to plan through (default ``wm.rollout``); ``tcwm plan``
            passes :meth:`TCWMPlanningEnv.imagine`.
    """

    def __init__(self, wm: Any, config: CEMConfig = CEMConfig(), rollout: Callable[..., Any] | None = None) -> None:
        self.wm = wm
        self.config = config
        self.rollout = rollout
        self.planner = CEMPlanner(config)
        self.action_width = int(wm.frameskip) * int(wm.action_dim)
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode: forget the warm start, the budget count and the timings."""
        self._prev: Tensor | None = None
        self.replans = 0
        self.plan_times: list[float] = []
        self.last_info: dict[str, Any] = {}
        if seed is not None:
            self.planner.reseed(seed)

    @property
    def exhausted(self) -> bool:
        """Whether the replanning budget ``max_replans`` is spent."""
        return self.replans >= self.config.max_replans

    def plan(self, z_hist: Tensor, z_goal: Tensor, a_hist: Any = None, goal_proprio: Any = None,
             init_mean: Any = None) -> np.ndarray:
        """One CEM plan: ``horizon`` model-step actions ``(K, fs * A)`` in ``[-1, 1]``.

        Args:
            z_hist: current latent ``(N, d)`` or history ``(H0, N, d)``.
            z_goal: goal latent ``(N, d)``.
            a_hist: env actions between the history frames ``(H0 - 1, fs * A)``.
            goal_proprio: raw goal proprio, for ``alpha_proprio > 0``.
            init_mean: warm start ``(K, fs * A)``; zeros when ``None``.
        """
        cfg = self.config
        cost = latent_goal_cost(self.wm, z_hist, z_goal, cfg.alpha_proprio, goal_proprio, a_hist, self.rollout)
        best, info = self.planner.optimize(cost, (cfg.horizon, self.action_width), init_mean=init_mean)
        self.replans += 1
        self.plan_times.append(info["time_s"])
        self.last_info = info
        log.debug("CEM plan %d: cost %.4g in %.2fs", self.replans, info["cost"], info["time_s"])
        return best.clamp(-1.0, 1.0).cpu().numpy().astype(np.float32)

    def act(self, z_now: Tensor, z_goal: Tensor, goal_proprio: Any = None, a_hist: Any = None) -> np.ndarray:
        """Replan from ``z_now`` and return the ``execute`` model steps to run, ``(execute, fs * A)``.

        ``z_now`` is the current latent ``(N, d)`` or an observed history ``(H0, N, d)`` with
        the actions between its frames in ``a_hist``.

        Raises:
            RuntimeError: when the replanning budget is spent (see :attr:`exhausted`).
        """
        if self.exhausted:
            raise RuntimeError(f"replanning budget of {self.config.max_replans} plans is spent; call reset()")
        k = self.config.execute
        init = None if self._prev is None else CEMPlanner.shift(self._prev, k)
        plan = self.plan(z_now, z_goal, a_hist=a_hist, goal_proprio=goal_proprio, init_mean=init)
        self._prev = torch.from_numpy(plan)
        return plan[:k]

    def env_actions(self, z_now: Tensor, z_goal: Tensor, goal_proprio: Any = None, a_hist: Any = None) -> np.ndarray:
        """:meth:`act` split into env steps: ``(execute * frameskip, action_dim)``."""
        return split_frameskip(self.act(z_now, z_goal, goal_proprio, a_hist), self.wm.frameskip)
