"""A retrieval planner: track the future of the nearest training frame with the LDP's inverse dynamics.

Every ``H_a`` model steps the frame observed now is looked up among the training windows of a
trained LDP planner, in the planner's own conditioning space (its standardised planning latent, or
every patch flattened and standardised for ``condition="patches"``). The nearest window's next
``H_a`` latents are the plan, and the LDP's IDM decodes the actions that track it. It replaces the
diffusion planner by a nearest-neighbour lookup; it uses the world model and the training data only,
never the simulator. Like the LDP paper's planner it is not goal-conditioned: on a task whose demos
all end in success (robosuite), following the nearest demo is the plan.

Four lookups (``mode``):

* ``frame``: the nearest frame among all training windows, at every plan. Successive plans may come
  from different demos.
* ``demo``: the demo whose *first* frame is nearest to the episode's first frame is chosen once per
  episode, and every later plan is the nearest of that demo's frames at or after the previous match and
  at most ``window`` frames ahead of it: the demo is followed forward, never backward.
* ``actions``: as ``demo``, but the demo is the one whose first ``match_actions`` env actions are nearest
  to the actions a ridge map predicts from the episode's first frame. The map (first-frame conditioning
  -> first actions) is fitted on the indexed demos, its regularisation chosen by leave-one-out error. Why:
  a plain distance between first frames weighs every feature alike, and on Can the arm's start-pose noise
  outweighs the few patches that show where the can is, though the latent holds the can's position (a
  linear probe recovers it); the demos' own actions say which features matter for what to do.
* ``probe``: as ``demo``, but the demo is the one whose recorded object position (``labels``, one row per
  indexed demo: the object's position at its first state, read from the dataset) is nearest to the
  position a ridge map predicts from the episode's first frame. It learns the lookup from privileged
  labels of the training data (as the proprio alignment does); at plan time it sees only the latent.

``replay=True`` executes the retrieved window's *recorded* env actions (the demo's own next ``H_a`` model
steps) instead of the IDM's decoding of its latents: a nearest-neighbour behaviour replay, re-aligned to the
observed frame at every plan. With ``open_loop=True`` it is not re-aligned: after the first plan the demo's
actions are replayed in order, ``H_a`` model steps per plan, as the demo took them. On Square the IDM, aimed
at a held-out demo's own latents, succeeds less often than replaying that demo's actions, so the IDM rather
than the lookup can be the limit; this tells them apart.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch

from agents.common import as_single, split_frameskip

__all__ = ["MODES", "RetrievalAgent", "RidgeFit", "first_object_positions", "retrieval_index", "ridge_fit"]

MODES: tuple[str, ...] = ("frame", "demo", "actions", "probe")
RIDGE_GRID: tuple[float, ...] = (1.0, 10.0, 100.0, 1000.0, 10000.0)
"""Regularisation strengths tried for the ``actions`` and ``probe`` maps (the lowest leave-one-out error wins)."""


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
                          norms=(agent.latent_norm, agent.cond_norm),
                          proprio_readout=agent.config.proprio_readout, readout=agent.readout)


def first_object_positions(task: Any, dataset: str | Path, label: str = "object") -> np.ndarray:
    """The object's position at the first state of each episode :func:`retrieval_index` indexes ``(n, 3)``;
    with its handle's beside it where the task has one (Square) ``(n, 6)``.

    Read from the dataset's recorded states (restored into ``task`` to decode them), offline; the
    ``probe`` lookup's labels. ``label="relative"``: each position's offset from the gripper
    (:func:`agents.ldp_tracking.start_label`).

    Raises:
        ValueError: a task without an object position (robosuite tasks have one).
    """
    from agents.ldp_data import select_episodes
    from agents.ldp_tracking import start_label
    from tcwm_gym.data import OfflineDataset

    out = []
    with OfflineDataset(Path(dataset)) as ds:
        for i in select_episodes(ds)[0]:
            state = ds.episode(int(i), keys=("states",))["states"][0]
            out.append(start_label(task, int(ds.episode_attrs(int(i))["seed"]), state, label))
    return np.stack(out)


@dataclass(frozen=True)
class RidgeFit:
    """A ridge regression ``y ~ (x - mu_x) @ weights + mu_y`` with its strength chosen by leave-one-out error."""

    lam: float
    """The chosen strength (of :data:`RIDGE_GRID`)."""
    loo_mse: float
    """Its leave-one-out squared error per output."""
    weights: torch.Tensor
    mu_x: torch.Tensor
    mu_y: torch.Tensor

    def predict(self, x: torch.Tensor) -> torch.Tensor:
        """Predictions for rows ``x`` ``(n, D)`` -> ``(n, K)``."""
        return (torch.as_tensor(x, dtype=torch.float32) - self.mu_x) @ self.weights + self.mu_y


def ridge_fit(x: torch.Tensor, y: torch.Tensor, grid: tuple[float, ...] = RIDGE_GRID) -> RidgeFit:
    """Ridge regression of ``y`` ``(n, K)`` on ``x`` ``(n, D)``, its strength the lowest leave-one-out error of ``grid``.

    Solved in the dual (an ``n x n`` system), since the rows are demos and the features many more.
    """
    x, y = torch.as_tensor(x, dtype=torch.float64), torch.as_tensor(y, dtype=torch.float64)
    mu_x, mu_y = x.mean(0), y.mean(0)
    xc, yc = x - mu_x, y - mu_y
    gram = xc @ xc.T
    best = None
    for lam in grid:
        inv = torch.linalg.inv(gram + lam * torch.eye(len(gram), dtype=gram.dtype))
        hat = gram @ inv
        loo = (yc - hat @ yc) / (1.0 - torch.diagonal(hat))[:, None]  # leave-one-out residuals, in closed form
        err = float((loo ** 2).mean())
        if best is None or err < best[0]:
            best = (err, lam, xc.T @ (inv @ yc))
    err, lam, w = best
    return RidgeFit(float(lam), err, w.float(), mu_x.float(), mu_y.float())


class RetrievalAgent:
    """Nearest-training-frame plans decoded by a trained LDP's inverse dynamics model.

    Args:
        ldp: the trained :class:`~agents.ldp.LDPAgent` (its IDM, conditioning and ``H_a``).
        index: :func:`retrieval_index` of the data to retrieve from.
        mode: ``frame``, ``demo``, ``actions`` or ``probe`` (module docstring).
        window: ``demo`` / ``actions``: env frames a plan may move ahead along the followed demo; ``None``: 4
            plans' worth.
        match_actions: ``actions``: env actions from a demo's start that choose it (capped at the shortest demo).
        labels: ``probe``: a label row per indexed demo, in index order (e.g. :func:`first_object_positions`).
        replay: execute the retrieved window's recorded actions, not the IDM's (module docstring).
        open_loop: after the first plan, advance along the retrieved demo by the steps executed instead of
            looking up the nearest frame again (with ``replay``: the demo's actions in order).

    Raises:
        ValueError: an index with no planner window, an unknown mode, a window < 1, or ``probe`` labels missing or
            not one row per indexed demo.
    """

    def __init__(self, ldp: Any, index: Any, mode: Literal["frame", "demo", "actions", "probe"] = "frame",
                 window: int | None = None, match_actions: int = 20, labels: np.ndarray | None = None,
                 replay: bool = False, open_loop: bool = False) -> None:
        if len(index.now_idx) == 0:
            raise ValueError("the retrieval index holds no planner window; index a dataset with successful episodes")
        if mode not in MODES:
            raise ValueError(f"unknown retrieval mode {mode!r}; use one of {MODES}")
        self.ldp, self.index, self.wm, self.mode = ldp, index, ldp.wm, mode
        self.replay, self.open_loop = bool(replay), bool(open_loop)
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
        self._match: int | None = None  # the window matched by the previous plan (a followed demo; open loop)
        # A frame -> the IDM pair (and so the recorded actions) starting at it; a demo's last fs frames have none.
        self._pair_of = {int(a): k for k, a in enumerate(index.pair_idx[:, 0])}
        self.ridge: dict[str, Any] | None = None
        if mode == "actions":
            self.ridge = self._fit_actions(match_actions)
        elif mode == "probe":
            if labels is None or len(labels) != len(self._first):
                raise ValueError(f"mode='probe' needs labels, one row per indexed demo ({len(self._first)}); got "
                                 f"{None if labels is None else len(labels)}")
            self.ridge = self._fit(torch.as_tensor(np.asarray(labels, np.float32).reshape(len(labels), -1)))

    def _fit(self, targets: torch.Tensor, **extra: Any) -> dict[str, Any]:
        """The ridge map from each demo's first-frame conditioning to its ``targets`` row, and the targets."""
        fit = ridge_fit(self._now[self._first], targets)
        return {"lam": fit.lam, "loo_mse": fit.loo_mse, "fit": fit, "targets": targets, **extra}

    def _fit_actions(self, count: int) -> dict[str, Any]:
        """The ridge map from a demo's first-frame conditioning to its first ``count`` env actions."""
        fs, idx, src = int(self.wm.frameskip), self.index, self._pair_of
        starts = idx.now_idx[self._first]
        lengths = idx.now_idx[self._last] - starts + 1
        steps = max(1, min(count, int(lengths.min())) // fs)  # model steps, each fs env actions
        try:
            y = np.stack([np.concatenate([idx.actions[src[int(s0) + fs * k]] for k in range(steps)])
                          for s0 in starts])
        except KeyError as err:  # an index built with the IDM on other episodes than the planner's
            raise ValueError("the actions lookup needs the IDM pairs of every indexed demo") from err
        return self._fit(torch.as_tensor(y, dtype=torch.float32), actions=steps * fs)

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
        if self.open_loop and self._match is not None:  # the demo's next frames, as it went (windows are per frame)
            step = int(self.config.execute) * int(self.wm.frameskip)
            self._match = min(self._match + step, int(self._last[self._demo_of(self._match)]))
            return self._match
        q = self.ldp.condition(as_single(z_now)).float().cpu()
        if self.mode == "frame":
            found = int(torch.argmin(((self._now - q) ** 2).sum(dim=1)))
            self._match = found if self.open_loop else None  # open loop: the demo of the first match is followed
            return found
        if self._match is None and self.ridge is not None:  # the demo whose actions / labels are as predicted
            pred = self.ridge["fit"].predict(q[None])[0]
            self._match = int(self._first[int(torch.argmin(((self.ridge["targets"] - pred) ** 2).sum(dim=1)))])
            return self._match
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
        if self.replay:
            out = self.recorded(self.nearest(z_now))
        else:
            acts = self.ldp.decode_actions(self.ldp.features(as_single(z_now)), self.plan(z_now))
            out = acts.clamp(-1.0, 1.0).cpu().numpy().astype(np.float32)
        self.plan_times.append(time.perf_counter() - t0)
        return out

    def recorded(self, window: int) -> np.ndarray:
        """The demo's recorded actions for the ``H_a`` model steps after window ``window``, ``(H_a, fs * A)``.

        Near a demo's end, where fewer model steps were recorded, its last recorded step is repeated.
        """
        fs, frame = int(self.wm.frameskip), int(self.index.now_idx[window])
        rows: list[int] = []
        for k in range(self.config.execute):
            row = self._pair_of.get(frame + fs * k)
            if row is None:
                break
            rows.append(row)
        if not rows:  # every window starts a full model step before its demo's end, so it has one pair
            raise ValueError("the retrieval index holds no recorded actions for this window; index the IDM pairs "
                             "of the planner's demos")
        rows += [rows[-1]] * (self.config.execute - len(rows))
        return np.clip(self.index.actions[rows], -1.0, 1.0).astype(np.float32)

    def env_actions(self, z_now: Any, z_goal: Any = None) -> np.ndarray:
        """:meth:`act` split into env steps: ``(H_a * frameskip, action_dim)``."""
        return split_frameskip(self.act(z_now, z_goal), self.wm.frameskip)
