"""A retrieval planner: track the future of the nearest training frame with the LDP's inverse dynamics.

Every ``H_a`` model steps the frame observed now is looked up among the training windows of a
trained LDP planner, in the planner's own conditioning space (its standardised planning latent, or
every patch flattened and standardised for ``condition="patches"``). The nearest window's next
``H_a`` latents are the plan, and the LDP's IDM decodes the actions that track it. It replaces the
diffusion planner by a nearest-neighbour lookup; it uses the world model and the training data only,
never the simulator. Like the LDP paper's planner it is not goal-conditioned: on a task whose demos
all end in success (robosuite), following the nearest demo is the plan.

Two lookups (``mode``):

* ``frame``: the nearest frame among all training windows, at every plan. Successive plans may come
  from different demos.
* ``demo``: the demo whose *first* frame is nearest to the episode's first frame is chosen once per
  episode (on robosuite the arm starts in one pose, so this matches the object's placement), and every
  later plan is the nearest of that demo's frames at or after the previous match and at most
  ``window`` frames ahead of it: the demo is followed forward, never backward.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch

from agents.common import as_single, split_frameskip

__all__ = ["MODES", "RetrievalAgent", "retrieval_index"]

MODES: tuple[str, ...] = ("frame", "demo")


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
        mode: ``frame`` or ``demo`` (module docstring).
        window: ``demo``: env frames a plan may move ahead along the followed demo; ``None``: 4 plans' worth.

    Raises:
        ValueError: an index with no planner window, an unknown mode or a window < 1.
    """

    def __init__(self, ldp: Any, index: Any, mode: Literal["frame", "demo"] = "frame",
                 window: int | None = None) -> None:
        if len(index.now_idx) == 0:
            raise ValueError("the retrieval index holds no planner window; index a dataset with successful episodes")
        if mode not in MODES:
            raise ValueError(f"unknown retrieval mode {mode!r}; use one of {MODES}")
        self.ldp, self.index, self.wm, self.mode = ldp, index, ldp.wm, mode
        self.window = int(window if window is not None else 4 * ldp.config.execute * ldp.wm.frameskip)
        if self.window < 1:
            raise ValueError(f"window={self.window} must be >= 1 frame")
        self.plan_times: list[float] = []
        # Keys of the current frames, gathered once: the lookup is then one distance computation.
        keys = index.latents if index.cond is None else index.cond
        self._now = torch.as_tensor(keys[index.now_idx], dtype=torch.float32)
        # A demo's windows are contiguous (one per frame, in time order); its last frame tells demos apart.
        end = np.asarray(index.end_idx)
        self._first = np.flatnonzero(np.r_[True, end[1:] != end[:-1]])
        self._last = np.r_[self._first[1:], len(end)] - 1
        self._match: int | None = None  # demo mode: the window matched by the previous plan

    @property
    def config(self) -> Any:
        """The LDP settings (``execute`` is the number of model steps per plan)."""
        return self.ldp.config

    def reset(self, seed: int | None = None) -> None:
        """Restart the IDM's sampling noise, the timings and (``demo``) the followed demo for a new episode."""
        self.ldp.reset(seed)
        self.plan_times = []
        self._match = None

    def _argmin(self, q: torch.Tensor, rows: np.ndarray) -> int:
        return int(rows[int(torch.argmin(((self._now[torch.as_tensor(rows)] - q) ** 2).sum(dim=1)))])

    def nearest(self, z_now: Any) -> int:
        """Index (into ``index.now_idx``) of the window retrieved for ``z_now`` (``demo``: and remember it)."""
        q = self.ldp.condition(as_single(z_now)).float().cpu()
        if self.mode == "frame":
            return int(torch.argmin(((self._now - q) ** 2).sum(dim=1)))
        if self._match is None:  # the episode's first plan: the demo whose first frame is nearest
            self._match = self._argmin(q, self._first)
            return self._match
        last = self._last[self._demo_of(self._match)]
        self._match = self._argmin(q, np.arange(self._match, min(self._match + self.window, last) + 1))
        return self._match

    def _demo_of(self, window: int) -> int:
        return int(np.searchsorted(self._first, window, side="right") - 1)

    @property
    def demo(self) -> int | None:
        """``demo`` mode: position (among the index's demos) of the demo followed this episode."""
        return None if self._match is None else self._demo_of(self._match)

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
