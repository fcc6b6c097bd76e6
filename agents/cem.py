"""Cross-entropy-method MPC in a world model's latent space (DINO-WM protocol, paper App. A.2).

:class:`CEMPlanner` is a generic optimiser of action sequences ``(K, dA)``. It samples in
the model's *standardised* action space, as DINO-WM does: ``u ~ N(mean, std)`` with
``std = init_std = 1`` meaning one data standard deviation and ``mean = 0`` the data mean;
:class:`ActionScale` maps ``u`` to raw env units (``u * std_data + mean_data``) and clips
to the action box ``[-1, 1]``. Sampling ``N(0, 1)`` in raw units instead would put most
candidates far outside what the model was trained on whenever an action dim's data std is
well below 1 (0.05 for robosuite rotations). Sample 0 is the mean itself (DINO-WM). Each
iteration scores all candidates in one batched call of the cost function and refits
``mean`` / ``std`` on the ``topk`` elites (the clipped candidates, mapped back, so the
mean is always a feasible plan). An optional ``stop`` callback sees the current mean after
every iteration and can end the search early (DINO-WM's simulator check, see
:mod:`agents.protocols`).

:class:`CEMAgent` runs the receding-horizon loop on a world model: plan ``horizon`` model
steps with :func:`~agents.objectives.latent_goal_cost`, execute the first ``execute`` of
them (``frameskip`` env steps each), replan from the new observation with the previous
mean shifted as the warm start (padded with the data mean, as DINO-WM pads with zeros).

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

from agents.common import split_frameskip
from agents.objectives import PROPRIO_DIMS, CostFn, latent_goal_cost

__all__ = ["CEMConfig", "ActionScale", "CEMPlanner", "latent_goal_cost", "CEMAgent", "CostFn", "StopFn"]

log = logging.getLogger(__name__)

StopFn = Callable[[Tensor], bool]
"""Called with the current mean plan ``(K, dA)`` in raw units after each iteration; True ends the search."""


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
    """Initial standard deviation of the sampling distribution, in data standard deviations (DINO-WM: 1)."""
    min_std: float = 0.05
    """Floor on the refitted standard deviation (data standard deviations), so the search never collapses."""
    execute: int = 5
    """Model steps of each plan executed before replanning (DINO-WM: 5 = 25 env steps at frameskip 5)."""
    alpha_proprio: float = 0.0
    """Weight of the proprio term of the cost (DINO-WM: 0 for Maze, 1 for Push-T/Wall)."""
    proprio_dims: str = "all"
    """Proprio dims the proprio-head term compares: all, or positions (the goal pose without its velocities)."""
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
        if self.proprio_dims not in PROPRIO_DIMS:
            raise ValueError(f"CEMConfig.proprio_dims={self.proprio_dims!r} is not one of {PROPRIO_DIMS}")


class ActionScale:
    """Standardised <-> raw actions: ``raw = clip(u * std + mean, -1, 1)``, ``u = (raw - mean) / std``.

    Args:
        mean: per-dim data mean ``(dA,)`` (default 0: the sampling space is the raw one).
        std: per-dim data std ``(dA,)`` (default 1).
        device: torch device.
    """

    def __init__(self, mean: Any = 0.0, std: Any = 1.0, device: str | torch.device = "cpu") -> None:
        self.mean = torch.as_tensor(np.asarray(mean, np.float32), device=device)
        self.std = torch.as_tensor(np.asarray(std, np.float32), device=device)
        if not bool((self.std > 0).all()):
            raise ValueError(f"action std must be > 0, got {self.std.tolist()}; re-train the model or pass std=1")

    @classmethod
    def from_world_model(cls, wm: Any, device: str | torch.device = "cpu") -> "ActionScale":
        """The model's training ``action_norm`` (per env step), tiled over the ``frameskip`` env
        steps of one model step, the layout of the actions CEM optimises."""
        fs = int(wm.frameskip)
        return cls(np.tile(wm.action_norm.mean, fs), np.tile(wm.action_norm.std, fs), device)

    def to_raw(self, u: Tensor) -> Tensor:
        """Standardised ``u`` -> raw actions in ``[-1, 1]`` (clipped)."""
        return (u * self.std + self.mean).clamp(-1.0, 1.0)

    def to_norm(self, a: Tensor) -> Tensor:
        """Raw actions -> standardised units."""
        return (a - self.mean) / self.std


class CEMPlanner:
    """Generic cross-entropy-method optimiser over action sequences in ``[-1, 1]``.

    Args:
        config: sampling settings (``samples``, ``topk``, ``iterations``, ``init_std``, ...).
        objective: default cost function used when :meth:`optimize` gets ``cost_fn=None``.
        scale: the standardised sampling space (default: raw units, mean 0, std 1).
    """

    def __init__(self, config: CEMConfig = CEMConfig(), objective: CostFn | None = None,
                 scale: ActionScale | None = None) -> None:
        self.config = config
        self.objective = objective
        self.device = torch.device(config.device)
        self.scale = scale or ActionScale(device=self.device)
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

    def sample(self, mean: Tensor, std: Tensor) -> tuple[Tensor, Tensor]:
        """One population: ``(u, raw)``, standardised samples (row 0 = ``mean``) and their clipped raw actions."""
        noise = torch.randn((self.config.samples, *mean.shape), generator=self.generator, device=self.device)
        u = mean + std * noise
        u[0] = mean  # DINO-WM: the current mean is always a candidate
        return u, self.scale.to_raw(u)

    @torch.no_grad()
    def optimize(self, cost_fn: CostFn | None, action_shape: tuple[int, int], init_mean: Any = None,
                 stop: StopFn | None = None) -> tuple[Tensor, dict[str, Any]]:
        """Minimise ``cost_fn`` over sequences of shape ``action_shape = (K, dA)``.

        Args:
            cost_fn: raw actions ``(N, K, dA)`` -> ``(N,)``, called once per iteration
                (``None``: the planner's ``objective``).
            action_shape: ``(K, dA)``.
            init_mean: initial mean ``(K, dA)`` in standardised units (a shifted previous
                mean, ``info["mean_norm"]``); zeros (the data mean) when ``None``.
            stop: called with the refitted mean (raw units) after each iteration; ``True``
                ends the search there.

        Returns:
            ``(mean (K, dA), info)``: the final mean in raw units (DINO-WM executes the mean)
            and ``{"cost", "costs", "iterations", "stopped", "time_s", "std", "mean_norm"}``,
            where ``cost`` is the lowest cost sampled in the last iteration, ``costs`` the
            per-iteration lowest costs and ``stopped`` whether ``stop`` ended the search.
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
            mean = torch.as_tensor(init_mean, dtype=torch.float32, device=self.device)
            if mean.shape != (k, da):
                raise ValueError(f"init_mean has shape {tuple(mean.shape)}, expected action_shape {(k, da)}")
            mean = self.scale.to_norm(self.scale.to_raw(mean))  # start from a feasible plan
        std = torch.full((k, da), float(cfg.init_std), device=self.device)
        best_costs: list[float] = []
        stopped = False
        for _ in range(cfg.iterations):
            _, actions = self.sample(mean, std)
            cost = torch.as_tensor(fn(actions)).to(self.device, torch.float32).reshape(-1)
            if cost.shape[0] != cfg.samples:
                raise ValueError(f"cost_fn returned {tuple(cost.shape)} costs for {cfg.samples} samples; return (N,)")
            cost = torch.nan_to_num(cost, nan=float("inf"))  # a diverged rollout is never an elite
            elite_idx = torch.topk(cost, cfg.topk, largest=False).indices
            # Refit on what was scored: the clipped candidates, back in standardised units.
            elites = self.scale.to_norm(actions[elite_idx])
            best_costs.append(float(cost[elite_idx[0]]))
            mean = elites.mean(0)
            std = elites.std(0, unbiased=cfg.topk > 1).clamp_(min=cfg.min_std)
            if stop is not None and stop(self.scale.to_raw(mean)):
                stopped = True
                break
        info = {"cost": best_costs[-1], "costs": best_costs, "iterations": len(best_costs), "stopped": stopped,
                "time_s": time.perf_counter() - t0, "std": float(std.mean()), "mean_norm": mean}
        return self.scale.to_raw(mean), info


class CEMAgent:
    """Receding-horizon CEM controller on a world model.

    The ``tcwm plan`` loop calls :meth:`env_actions` (or :meth:`act`) with the current and
    goal latents, executes what it returns, and calls again; the previous mean, shifted by
    the executed steps, warm-starts the next plan. Each plan's wall time is kept in
    ``plan_times``. Sampling is in the model's standardised action space
    (:meth:`ActionScale.from_world_model`).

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
        self.planner = CEMPlanner(config, scale=ActionScale.from_world_model(wm, config.device))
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

    def optimize(self, cost: CostFn, init_mean: Any = None, stop: StopFn | None = None) -> np.ndarray:
        """One CEM plan of ``cost``: ``horizon`` model-step raw actions ``(K, fs * A)`` in ``[-1, 1]``."""
        best, info = self.planner.optimize(cost, (self.config.horizon, self.action_width), init_mean=init_mean,
                                           stop=stop)
        self.replans += 1
        self.plan_times.append(info["time_s"])
        self.last_info = info
        log.debug("CEM plan %d: cost %.4g in %.2fs (%d iterations)", self.replans, info["cost"], info["time_s"],
                  info["iterations"])
        return best.cpu().numpy().astype(np.float32)

    def plan(self, z_hist: Tensor, z_goal: Tensor, a_hist: Any = None, goal_proprio: Any = None,
             init_mean: Any = None, stop: StopFn | None = None) -> np.ndarray:
        """One CEM plan: ``horizon`` model-step actions ``(K, fs * A)`` in ``[-1, 1]``.

        Args:
            z_hist: current latent ``(N, d)`` or history ``(H0, N, d)``.
            z_goal: goal latent ``(N, d)``.
            a_hist: env actions between the history frames ``(H0 - 1, fs * A)``.
            goal_proprio: raw goal proprio, for ``alpha_proprio > 0``.
            init_mean: warm start ``(K, fs * A)`` in standardised units; the data mean when ``None``.
            stop: early-stop callback on the current mean (see :meth:`CEMPlanner.optimize`).
        """
        cfg = self.config
        cost = latent_goal_cost(self.wm, z_hist, z_goal, cfg.alpha_proprio, goal_proprio, a_hist, self.rollout,
                                proprio_dims=cfg.proprio_dims)
        return self.optimize(cost, init_mean=init_mean, stop=stop)

    def _receding(self, make_plan: Callable[[Tensor | None], np.ndarray]) -> np.ndarray:
        """Budget check, warm start from the shifted previous mean, and the ``execute`` steps to run."""
        if self.exhausted:
            raise RuntimeError(f"replanning budget of {self.config.max_replans} plans is spent; call reset()")
        k = self.config.execute
        init = None if self._prev is None else CEMPlanner.shift(self._prev, k)
        plan = make_plan(init)
        self._prev = self.last_info["mean_norm"].detach().cpu()
        return plan[:k]

    def act(self, z_now: Tensor, z_goal: Tensor, goal_proprio: Any = None, a_hist: Any = None,
            stop: StopFn | None = None) -> np.ndarray:
        """Replan from ``z_now`` and return the ``execute`` model steps to run, ``(execute, fs * A)``.

        ``z_now`` is the current latent ``(N, d)`` or an observed history ``(H0, N, d)`` with
        the actions between its frames in ``a_hist``.

        Raises:
            RuntimeError: when the replanning budget is spent (see :attr:`exhausted`).
        """
        return self._receding(lambda init: self.plan(z_now, z_goal, a_hist=a_hist, goal_proprio=goal_proprio,
                                                     init_mean=init, stop=stop))

    def act_cost(self, cost: CostFn, stop: StopFn | None = None) -> np.ndarray:
        """:meth:`act` with a caller's cost in place of the latent goal cost (same warm start, budget and
        executed steps), e.g. the waypoint graph's cost-to-go; ``(execute, fs * A)``."""
        return self._receding(lambda init: self.optimize(cost, init_mean=init, stop=stop))

    def env_actions(self, z_now: Tensor, z_goal: Tensor, goal_proprio: Any = None, a_hist: Any = None,
                    stop: StopFn | None = None) -> np.ndarray:
        """:meth:`act` split into env steps: ``(execute * frameskip, action_dim)``."""
        return split_frameskip(self.act(z_now, z_goal, goal_proprio, a_hist, stop), self.wm.frameskip)
