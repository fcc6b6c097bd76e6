"""Denoising losses of a trained LDP on any dataset: its training demos, or demos it never saw.

Why: the training loss in ``loss.csv`` only says the optimiser converged. The same estimator
on held-out demos (another collection seed of the task) says whether the planner generalises
or memorises its windows, i.e. whether more demos or fewer steps is the next move. The losses
are computed exactly as in training (uniform DDPM timesteps, Gaussian noise, MSE to the
noise), with the trained planner's own latent standardisation, in eval mode and under a fixed
seed, so the number on the training demos is comparable to the end of ``loss.csv`` and two
datasets are scored with the same noise draws per window.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from agents.ldp import LDPAgent
from agents.ldp_data import build_ldp_data

__all__ = ["denoising_losses"]


def _batches(n: int, size: int) -> list[slice]:
    return [slice(i, min(i + size, n)) for i in range(0, n, size)]


@torch.no_grad()
def denoising_losses(agent: LDPAgent, dataset: Any, cache: Any = None, draws: int = 4, seed: int = 0,
                     batch_size: int = 1024) -> dict[str, Any]:
    """Mean planner and IDM denoising MSE of ``agent`` over every window / pair of ``dataset``.

    Args:
        agent: a trained planner + IDM (:meth:`LDPAgent.load`), with its world model.
        dataset: a dataset of the agent's task (path or open dataset); the episodes training
            would select (successful ones) are scored.
        cache: its token cache (``None``: the default path of the world model's encoder).
        draws: noise / timestep draws per window and per pair.
        seed: seed of those draws (and of 'future' goals).
        batch_size: windows per forward pass.

    Returns:
        ``planner_loss``, ``idm_loss``, and the counts (episodes, windows, pairs) they average over.
    """
    cfg = agent.config
    data = build_ldp_data(agent.wm, dataset, cache, agent.dims, cfg.horizon, cfg.idm_all_episodes,
                          condition=cfg.condition, norms=(agent.latent_norm, agent.cond_norm),
                          proprio_readout=agent.config.proprio_readout, readout=agent.readout)
    dev = agent.device
    z = torch.from_numpy(data.latents).to(dev)
    c = z if data.cond is None else torch.from_numpy(data.cond).to(dev)
    acts = torch.from_numpy(data.actions).to(dev)
    gen = torch.Generator(device=dev).manual_seed(int(seed))
    rng = np.random.default_rng(seed)
    sched = agent.schedule
    total_p, total_i = 0.0, 0.0
    for _ in range(draws):
        for sl in _batches(len(data.now_idx), batch_size):
            x0 = z[data.plan_idx[sl]]
            goal = None
            if cfg.goal_conditioned:
                gi = (data.end_idx[sl] if cfg.goal == "final"
                      else rng.integers(data.lo_idx[sl], data.end_idx[sl] + 1))
                goal = c[gi]
            noise = torch.randn(x0.shape, generator=gen, device=dev)
            t = sched.sample_timesteps(len(x0), generator=gen, device=dev)
            eps = agent.planner(sched.q_sample(x0, t, noise), t, c[data.now_idx[sl]], goal)
            total_p += float(((eps - noise) ** 2).mean(dim=(1, 2)).sum())
        for sl in _batches(len(data.pair_idx), batch_size):
            a0 = acts[sl]
            noise = torch.randn(a0.shape, generator=gen, device=dev)
            t = sched.sample_timesteps(len(a0), generator=gen, device=dev)
            zk, zn = z[data.pair_idx[sl, 0]], z[data.pair_idx[sl, 1]]
            total_i += float(((agent.idm(sched.q_sample(a0, t, noise), t, zk, zn) - noise) ** 2).mean(dim=1).sum())
    n_w, n_p = len(data.now_idx), len(data.pair_idx)
    return {"planner_loss": total_p / (draws * n_w), "idm_loss": total_i / (draws * n_p),
            "episodes": data.summary["episodes"], "windows": n_w, "pairs": n_p, "draws": draws, "seed": seed}
