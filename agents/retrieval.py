"""A retrieval planner: track the future of the nearest training frame with the LDP's inverse dynamics.

Every ``H_a`` model steps the frame observed now is looked up among the training windows of a
trained LDP planner, in the planner's own conditioning space (its standardised planning latent, or
every patch flattened and standardised for ``condition="patches"``). The nearest window's next
``H_a`` latents are the plan, and the LDP's IDM decodes the actions that track it. It replaces the
diffusion planner by a nearest-neighbour lookup; it uses the world model and the training data only,
never the simulator. Like the LDP paper's planner it is not goal-conditioned: on a task whose demos
all end in success (robosuite), following the nearest demo is the plan.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from agents.common import as_single, split_frameskip

__all__ = ["RetrievalAgent", "retrieval_index"]


def retrieval_index(wm: Any, agent: Any, dataset: str | Path, cache: Any = None) -> Any:
    """The planner's training windows of ``dataset``, scaled with the planner's own standardisations.

    Args:
        wm: the world model the planner plans in.
        agent: the trained :class:`~agents.ldp.LDPAgent` (its dims, horizon, conditioning and norms).
        dataset: the dataset (path) whose successful episodes are indexed.
        cache: its token cache (``None``: the default path next to the dataset).

    Returns:
        :class:`~agents.ldp_data.LDPData`.
    """
    from agents.ldp_data import build_ldp_data

    return build_ldp_data(wm, dataset, cache, agent.dims, agent.config.horizon, condition=agent.config.condition,
                          norms=(agent.latent_norm, agent.cond_norm))


class RetrievalAgent:
    """Nearest-training-frame plans decoded by a trained LDP's inverse dynamics model.

    Args:
        ldp: the trained :class:`~agents.ldp.LDPAgent` (its IDM, conditioning and ``H_a``).
        index: :func:`retrieval_index` of the data to retrieve from.

    Raises:
        ValueError: an index with no planner window.
    """

    def __init__(self, ldp: Any, index: Any) -> None:
        if len(index.now_idx) == 0:
            raise ValueError("the retrieval index holds no planner window; index a dataset with successful episodes")
        self.ldp, self.index, self.wm = ldp, index, ldp.wm
        self.plan_times: list[float] = []
        # Keys of the current frames, gathered once: the lookup is then one distance computation.
        keys = index.latents if index.cond is None else index.cond
        self._now = torch.as_tensor(keys[index.now_idx], dtype=torch.float32)

    @property
    def config(self) -> Any:
        """The LDP settings (``execute`` is the number of model steps per plan)."""
        return self.ldp.config

    def reset(self, seed: int | None = None) -> None:
        """Restart the IDM's sampling noise (and the timings) for a new episode."""
        self.ldp.reset(seed)
        self.plan_times = []

    def nearest(self, z_now: Any) -> int:
        """Index (into ``index.now_idx``) of the training window whose current frame is nearest to ``z_now``."""
        q = self.ldp.condition(as_single(z_now)).float().cpu()
        return int(torch.argmin(((self._now - q) ** 2).sum(dim=1)))

    def plan(self, z_now: Any) -> torch.Tensor:
        """The retrieved window's next ``H_a`` normalised planning latents ``(H_a, d')``."""
        rows = self.index.plan_idx[self.nearest(z_now), : self.config.execute]
        return torch.as_tensor(self.index.latents[rows], dtype=torch.float32, device=self.ldp.device)

    def act(self, z_now: Any, z_goal: Any = None) -> np.ndarray:
        """The ``H_a`` model steps toward the retrieved window's future, ``(H_a, fs * A)`` in ``[-1, 1]``.

        ``z_goal`` is accepted for the planners' common call and ignored (the planner is not goal-conditioned).
        """
        t0 = time.perf_counter()
        acts = self.ldp.decode_actions(self.ldp.features(as_single(z_now)), self.plan(z_now))
        self.plan_times.append(time.perf_counter() - t0)
        return acts.clamp(-1.0, 1.0).cpu().numpy().astype(np.float32)

    def env_actions(self, z_now: Any, z_goal: Any = None) -> np.ndarray:
        """:meth:`act` split into env steps: ``(H_a * frameskip, action_dim)``."""
        return split_frameskip(self.act(z_now, z_goal), self.wm.frameskip)
