"""DDPM machinery and the two small epsilon-networks of latent diffusion planning (LDP).

* :class:`DDPMSchedule`: the noise schedule (cosine, Nichol & Dhariwal 2021, or linear),
  forward noising ``q_sample``, ``x0`` recovery and the ancestral reverse step.
* :class:`LatentPlanner`: ``eps_psi(z_{t+1:t+H}; z_t, [z_goal], tau)`` (paper §2.3, L_LDP).
* :class:`InverseDynamics`: ``eps_xi(a_k; z_k, z_{k+1}, tau)`` (L_IDM) over the
  frameskip-concatenated action of one model step.

Both networks are residual MLPs with FiLM conditioning on (condition, sinusoidal timestep)
embeddings, the conditioning Diffusion Policy uses in its U-Net, flattened because the
inputs are small: ``H_p * d`` for the planner (8 x 64 on the cpu profile), ``fs * A`` for the IDM.
MLPs of this size train in minutes on one CPU core, where a 1-D U-Net would not gain much
over a horizon of 8.

Example:
    >>> s = DDPMSchedule(50)
    >>> x0 = torch.randn(4, 3); noise = torch.randn(4, 3); t = torch.tensor([0, 10, 30, 49])
    >>> torch.allclose(s.predict_x0(s.q_sample(x0, t, noise), t, noise), x0, atol=1e-3)
    True
"""

from __future__ import annotations

import math
from typing import Callable, Literal

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = ["DDPMSchedule", "timestep_embedding", "EpsMLP", "LatentPlanner", "InverseDynamics"]


class DDPMSchedule:
    """Discrete DDPM noise schedule with ``num_steps`` steps (index ``t = 0 .. T-1``).

    Args:
        num_steps: diffusion steps T.
        schedule: ``"cosine"`` (squared-cosine alpha-bar, s = 0.008, betas capped at 0.999) or
            ``"linear"`` (DDPM's beta 1e-4 .. 0.02 at T = 1000, both scaled by 1000 / T, the end capped at 0.5).
        device: torch device of the tables.
    """

    def __init__(self, num_steps: int = 50, schedule: Literal["cosine", "linear"] = "cosine",
                 device: torch.device | str = "cpu") -> None:
        if num_steps < 1:
            raise ValueError(f"num_steps={num_steps} must be >= 1")
        t = torch.arange(num_steps + 1, dtype=torch.float64)
        if schedule == "cosine":
            f = torch.cos((t / num_steps + 0.008) / 1.008 * math.pi / 2) ** 2
            betas = (1 - f[1:] / f[:-1]).clamp(max=0.999)
        elif schedule == "linear":
            scale = 1000.0 / num_steps  # keeps the total noise of the 1000-step DDPM schedule
            betas = torch.linspace(1e-4 * scale, min(0.02 * scale, 0.5), num_steps, dtype=torch.float64)
        else:
            raise ValueError(f"schedule={schedule!r}; use 'cosine' or 'linear'")
        self.num_steps, self.schedule = int(num_steps), schedule
        ab = torch.cumprod(1 - betas, 0)
        ab_prev = torch.cat([ab.new_ones(1), ab[:-1]])
        self.betas = betas.float().to(device)
        self.alphas_cumprod = ab.float().to(device)
        self.alphas_cumprod_prev = ab_prev.float().to(device)
        # Posterior q(x_{t-1} | x_t, x_0) = N(c0 * x0 + ct * x_t, var), computed in float64.
        self.post_c0 = (betas * ab_prev.sqrt() / (1 - ab)).float().to(device)
        self.post_ct = ((1 - ab_prev) * (1 - betas).sqrt() / (1 - ab)).float().to(device)
        self.post_var = (betas * (1 - ab_prev) / (1 - ab)).float().to(device)

    def _at(self, table: Tensor, t: Tensor | int, x: Tensor) -> Tensor:
        v = table[t] if isinstance(t, int) else table[t.to(table.device).long()]
        return v.reshape(v.shape + (1,) * (x.dim() - v.dim())).to(x)

    def sample_timesteps(self, n: int, generator: torch.Generator | None = None,
                         device: torch.device | str = "cpu") -> Tensor:
        """Uniform training timesteps ``(n,)`` in ``0 .. T-1``."""
        return torch.randint(0, self.num_steps, (n,), generator=generator, device=device)

    def q_sample(self, x0: Tensor, t: Tensor | int, noise: Tensor) -> Tensor:
        """Forward noising ``x_t = sqrt(ab_t) x0 + sqrt(1 - ab_t) noise``; ``t`` is ``(B,)`` or an int."""
        ab = self._at(self.alphas_cumprod, t, x0)
        return ab.sqrt() * x0 + (1 - ab).sqrt() * noise

    def predict_x0(self, xt: Tensor, t: Tensor | int, eps: Tensor) -> Tensor:
        """The ``x0`` implied by ``x_t`` and a noise estimate: the inverse of :meth:`q_sample`."""
        ab = self._at(self.alphas_cumprod, t, xt)
        return (xt - (1 - ab).sqrt() * eps) / ab.sqrt()

    def step(self, xt: Tensor, t: int, eps: Tensor, generator: torch.Generator | None = None,
             clip: float | None = None) -> Tensor:
        """One ancestral DDPM step ``x_t -> x_{t-1}`` (no noise is added at ``t = 0``).

        Args:
            xt: current sample.
            t: the current step index (the same for the whole batch).
            eps: the network's noise estimate at ``(xt, t)``.
            generator: RNG of the added noise.
            clip: clamp the implied ``x0`` to ``[-clip, clip]`` (actions: 1). Needed with few steps:
                the last cosine beta is 0.999, so the first reverse step multiplies the noise
                estimate's error by ``1 / sqrt(1 - 0.999) ~ 32`` unless ``x0`` is bounded.
        """
        x0 = self.predict_x0(xt, t, eps)
        if clip is not None:
            x0 = x0.clamp(-clip, clip)
        mean = self._at(self.post_c0, t, xt) * x0 + self._at(self.post_ct, t, xt) * xt
        if t == 0:
            return mean
        noise = torch.randn(xt.shape, generator=generator, device=xt.device, dtype=xt.dtype)
        return mean + self._at(self.post_var, t, xt).sqrt() * noise

    @torch.no_grad()
    def sample(self, eps_fn: Callable[[Tensor, Tensor], Tensor], shape: tuple[int, ...],
               generator: torch.Generator | None = None, clip: float | None = None,
               device: torch.device | str = "cpu") -> Tensor:
        """The full reverse chain from ``N(0, I)``: ``eps_fn(x_t, t (B,))`` is called ``T`` times."""
        x = torch.randn(shape, generator=generator, device=device)
        for t in reversed(range(self.num_steps)):
            eps = eps_fn(x, torch.full((shape[0],), t, dtype=torch.long, device=device))
            x = self.step(x, t, eps, generator=generator, clip=clip)
        return x


def timestep_embedding(t: Tensor, dim: int, max_period: float = 10000.0) -> Tensor:
    """Sinusoidal embedding of integer timesteps ``(B,) -> (B, dim)`` (Transformer / DDPM)."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, dtype=torch.float32, device=t.device) / half)
    args = t.float()[:, None] * freqs[None]
    emb = torch.cat([torch.cos(args), torch.sin(args)], dim=-1)
    return F.pad(emb, (0, dim % 2))


class _FiLMBlock(nn.Module):
    """Pre-norm residual MLP block whose hidden features are scaled and shifted by the condition."""

    def __init__(self, hidden: int, cond_dim: int) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(hidden)
        self.fc1 = nn.Linear(hidden, hidden)
        self.film = nn.Linear(cond_dim, 2 * hidden)
        self.fc2 = nn.Linear(hidden, hidden)
        nn.init.zeros_(self.fc2.weight)  # each block starts as the identity
        nn.init.zeros_(self.fc2.bias)

    def forward(self, h: Tensor, c: Tensor) -> Tensor:
        scale, shift = self.film(c).chunk(2, dim=-1)
        x = F.silu(self.fc1(self.norm(h))) * (1 + scale) + shift
        return h + self.fc2(F.silu(x))


class EpsMLP(nn.Module):
    """Noise predictor ``eps(x; cond, t)`` for flat ``x (B, x_dim)`` and ``cond (B, cond_dim)``.

    Args:
        x_dim: width of the noised variable.
        cond_dim: width of the conditioning vector.
        hidden: width of the residual stream.
        depth: residual FiLM blocks.
        t_dim: width of the sinusoidal timestep embedding.
    """

    def __init__(self, x_dim: int, cond_dim: int, hidden: int = 256, depth: int = 3, t_dim: int = 64) -> None:
        super().__init__()
        self.t_dim = t_dim
        self.t_mlp = nn.Sequential(nn.Linear(t_dim, hidden), nn.SiLU(), nn.Linear(hidden, hidden))
        self.c_mlp = nn.Sequential(nn.Linear(cond_dim, hidden), nn.SiLU(), nn.Linear(hidden, hidden))
        self.inp = nn.Linear(x_dim + cond_dim, hidden)
        self.blocks = nn.ModuleList(_FiLMBlock(hidden, hidden) for _ in range(depth))
        self.out = nn.Sequential(nn.LayerNorm(hidden), nn.Linear(hidden, x_dim))

    def forward(self, x: Tensor, t: Tensor, cond: Tensor) -> Tensor:
        c = F.silu(self.t_mlp(timestep_embedding(t, self.t_dim)) + self.c_mlp(cond))
        h = self.inp(torch.cat([x, cond], dim=-1))
        for blk in self.blocks:
            h = blk(h, c)
        return self.out(h)


class LatentPlanner(nn.Module):
    """``eps_psi`` over a future latent trajectory ``(B, H_p, d)`` given ``z_now`` (and ``z_goal``).

    Args:
        latent_dim: width ``d`` of one (pooled / task-centric, normalised) latent.
        horizon: planned latents ``H_p``.
        goal_conditioned: also condition on the goal latent.
        hidden, depth: size of the residual MLP.
        cond_dim: width of one conditioning latent (``z_now``, ``z_goal``) when it is not the
            planned latent itself (e.g. every patch of the current frame); ``None``: ``latent_dim``.
    """

    def __init__(self, latent_dim: int, horizon: int, goal_conditioned: bool = True, hidden: int = 512,
                 depth: int = 3, cond_dim: int | None = None) -> None:
        super().__init__()
        self.latent_dim, self.horizon, self.goal_conditioned = int(latent_dim), int(horizon), bool(goal_conditioned)
        self.cond_dim = int(latent_dim if cond_dim is None else cond_dim)
        cond = self.cond_dim * (2 if goal_conditioned else 1)
        self.net = EpsMLP(self.horizon * self.latent_dim, cond, hidden, depth)

    def forward(self, x: Tensor, t: Tensor, z_now: Tensor, z_goal: Tensor | None = None) -> Tensor:
        if self.goal_conditioned:
            if z_goal is None:
                raise ValueError("this planner is goal-conditioned: pass z_goal")
            cond = torch.cat([z_now, z_goal], dim=-1)
        else:
            cond = z_now
        return self.net(x.flatten(1), t, cond).view_as(x)


class InverseDynamics(nn.Module):
    """Diffusion IDM ``eps_xi(a; z_k, z_{k+1}, t)`` over the action ``(B, fs * A)`` of one model step.

    Args:
        latent_dim: width ``d`` of one latent.
        action_width: ``frameskip * action_dim``.
        hidden, depth: size of the residual MLP.
    """

    def __init__(self, latent_dim: int, action_width: int, hidden: int = 256, depth: int = 3) -> None:
        super().__init__()
        self.latent_dim, self.action_width = int(latent_dim), int(action_width)
        self.net = EpsMLP(self.action_width, 2 * self.latent_dim, hidden, depth)

    def forward(self, a: Tensor, t: Tensor, z_k: Tensor, z_next: Tensor) -> Tensor:
        # The difference is the most action-informative feature; give it to the net directly.
        return self.net(a, t, torch.cat([z_k, z_next - z_k], dim=-1))
