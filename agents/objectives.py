"""Planning objectives in a world model's latent space: the latent goal cost and its proprio term.

:func:`latent_goal_cost` is DINO-WM's ``objective_fn_last``: the mean squared error of the
last predicted latent to the goal latent, for all candidates of one CEM iteration rolled
out in a single batched call, plus ``alpha_proprio`` times a proprio term whose form
depends on what the model has (:func:`proprio_term_kind`):

* ``dinowm``: the latent is ``[visual tokens, proprio embedding]`` per patch; the latent
  term compares the visual channels only and the proprio term the proprio-embedding
  channels, exactly as DINO-WM does.
* ``tcwm`` with a proprio head (``use_sdyn``): the head's predicted proprio at the last
  step vs the goal frame's measured proprio, both standardised by the model's proprio
  normaliser so that no dimension dominates by its units. The head is trained by direct
  regression on the next proprio (L^s_dyn), so its output is in the goal's own units and
  its error is an interpretable state error. The z^s block is not used here: it is
  aligned to proprio only contrastively (InfoNCE, scale-free) and is already inside the
  latent MSE term, so adding it would only re-weight dims that are counted once already.
* ``tcwm`` without a proprio head (the w/o L^s_dyn ablation) but with the alignment head:
  the z^s block (``wm.task_dims``) of the pooled last latent vs the goal's pooled z^s, the
  only proprio-aligned part such a model has.

A model with none of these (``muzero``, or tcwm without both heads) has no proprio term;
asking for one is an error that names the fix.

``proprio_dims="positions"`` restricts the proprio-head term to the proprio dims that are not
velocities (:func:`position_dims`, by the task's proprio names). A goal is a pose: its success
tests compare positions (qpos, x-y), while the goal frame's velocities are whatever the motion
that produced it had, so matching them at the last planned step asks the arm to pass through
the goal at that speed rather than to stop there.
"""

from __future__ import annotations

import re
from typing import Any, Callable, Literal

import numpy as np
import torch
from torch import Tensor

from agents.common import as_history, as_single

__all__ = ["CostFn", "latent_goal_cost", "batched_rollout", "proprio_term_kind", "position_dims", "PROPRIO_DIMS"]

CostFn = Callable[[Tensor], Tensor]
"""Batched cost: actions ``(N, K, dA)`` -> costs ``(N,)`` (lower is better)."""

ProprioTerm = Literal["channels", "head", "zs"]
ProprioDims = Literal["all", "positions"]
PROPRIO_DIMS: tuple[str, ...] = ("all", "positions")
"""Which proprio dims the proprio-head term compares (``positions``: all but the velocities)."""
# Velocity names of the tasks' proprio: dm-control `velocity[i]`, robosuite `*_vel[i]` / `*_qvel[i]`,
# the 2-D tasks' `vx`, `vy` and Push-T's `agent_vx`.
_VELOCITY = re.compile(r"(^|_)(q?vel|velocity|v[xyz])$")


def position_dims(names: Any) -> np.ndarray:
    """Indices of the proprio dims that are not velocities, from the task's ``proprio_names``.

    Raises:
        ValueError: no name is a velocity (nothing to leave out) or every name is one.
    """
    keep = [i for i, n in enumerate(names) if not _VELOCITY.search(str(n).split("[")[0])]
    if not keep or len(keep) == len(names):
        raise ValueError(f"proprio {tuple(names)} has {'no' if keep else 'only'} velocity dims to leave out; "
                         "use --proprio-dims all")
    return np.asarray(keep, dtype=np.int64)


def proprio_term_kind(wm: Any) -> ProprioTerm:
    """Which proprio term ``alpha_proprio > 0`` adds for this model (see the module docstring).

    Raises:
        ValueError: the model has no proprio head, no proprio channels and no z^s block.
    """
    if wm.method == "dinowm":
        return "channels"
    if wm.model.proprio_head is not None:
        return "head"
    if len(wm.task_dims):
        return "zs"
    raise ValueError(f"alpha_proprio > 0 needs a proprio head, proprio channels (dinowm) or a z^s block; this "
                     f"{wm.method} model has none; set --alpha-proprio 0")


def latent_goal_cost(wm: Any, z_hist: Tensor, z_goal: Tensor, alpha_proprio: float = 0.0,
                     goal_proprio: Any = None, a_hist: Any = None, rollout: Callable[..., Any] | None = None,
                     proprio_dims: ProprioDims = "all") -> CostFn:
    """DINO-WM's planning objective for a :class:`~tcwm_gym.world_model.TCWMWorldModel`.

    Args:
        wm: the world model.
        z_hist: observed latents ``(N_tok, d)``, ``(H0, N_tok, d)`` or ``(1, H0, N_tok, d)``.
        z_goal: goal latent ``(N_tok, d)`` or ``(1, N_tok, d)``.
        alpha_proprio: weight of the proprio term (module docstring: which term, and why).
        goal_proprio: raw goal proprio ``(P,)``; needed by the proprio-head term.
        a_hist: env actions between the history frames ``(H0 - 1, fs * A)`` when ``H0 > 1``.
        rollout: ``rollout(z_hist, actions, a_hist=..., return_proprio=...)`` used for the
            batched imagination, e.g. :meth:`TCWMPlanningEnv.imagine`; default ``wm.rollout``.

    Returns:
        A cost function of raw env actions ``(N, K, fs * A)`` -> ``(N,)``.
    """
    dev = wm.device
    zh, zg = as_history(z_hist, dev), as_single(z_goal, dev)
    if zh.shape[-2:] != zg.shape:
        raise ValueError(f"z_hist {tuple(zh.shape)} and z_goal {tuple(zg.shape)} must share (N, d)")
    imagine = batched_rollout(wm, zh, a_hist, rollout)
    kind = proprio_term_kind(wm) if alpha_proprio > 0 else None
    if wm.method == "dinowm":
        kind = "channels"  # the latent term must drop the proprio channels even at alpha = 0
    use_head = kind == "head"
    if use_head:
        if goal_proprio is None:
            raise ValueError("alpha_proprio > 0 needs goal_proprio (the goal's raw proprio vector); a goal image "
                             "needs goal_proprio in reset(options=...)")
        gp = wm.proprio_norm(torch.as_tensor(np.asarray(goal_proprio, np.float32), device=dev).reshape(1, -1))
    keep = _kept_proprio(wm, proprio_dims, kind if alpha_proprio > 0 else None)
    if keep is not None:
        keep = torch.as_tensor(keep, device=dev)
        gp = gp[:, keep]
    if kind == "zs":
        dims = torch.as_tensor(wm.task_dims, device=dev)
        g_zs = zg.mean(-2)[dims]

    def cost(actions: Tensor) -> Tensor:
        out = imagine(actions, use_head)
        z_last = (out[0] if use_head else out)[:, -1]
        if kind == "channels":
            vis, prop = wm.model.split_latent(z_last - zg)
            c = vis.pow(2).mean((1, 2))
            return c + alpha_proprio * prop.pow(2).mean((1, 2)) if alpha_proprio > 0 else c
        c = (z_last - zg).pow(2).mean((1, 2))
        if use_head:
            pred = wm.proprio_norm(out[1][:, -1])
            c = c + alpha_proprio * ((pred if keep is None else pred[:, keep]) - gp).pow(2).mean(1)
        elif kind == "zs":
            c = c + alpha_proprio * (z_last.mean(-2)[:, dims] - g_zs).pow(2).mean(1)
        return c

    return cost


def batched_rollout(wm: Any, z_hist: Any, a_hist: Any = None,
                    rollout: Callable[..., Any] | None = None) -> Callable[[Tensor, bool], Any]:
    """``(actions (S, K, fs * A), return_proprio) -> rollout`` of every candidate from one observed history.

    The history ``z_hist`` (any shape :func:`~agents.common.as_history` takes) and its actions ``a_hist``
    are shared by all ``S`` candidates; ``rollout`` defaults to ``wm.rollout``.
    """
    rollout = rollout or wm.rollout
    zh = as_history(z_hist, wm.device)
    ah = None if a_hist is None else torch.as_tensor(np.asarray(a_hist, np.float32), device=wm.device).reshape(
        1, zh.shape[1] - 1, -1)

    def imagine(actions: Tensor, return_proprio: bool = False) -> Any:
        n = actions.shape[0]
        return rollout(zh.expand(n, *zh.shape[1:]), actions, a_hist=None if ah is None else ah.expand(n, *ah.shape[1:]),
                       return_proprio=return_proprio)

    return imagine


def _kept_proprio(wm: Any, proprio_dims: str, kind: ProprioTerm | None) -> np.ndarray | None:
    """The proprio-head dims compared (``None``: all), or an error where ``positions`` cannot apply."""
    if proprio_dims not in PROPRIO_DIMS:
        raise ValueError(f"proprio_dims={proprio_dims!r} is not one of {PROPRIO_DIMS}")
    if proprio_dims == "all" or kind is None:  # alpha = 0: no proprio term to restrict
        return None
    if kind != "head":
        raise ValueError(f"--proprio-dims positions needs a proprio head (it restricts the head's term); this "
                         f"{wm.method} model's proprio term is its {kind}: use --proprio-dims all")
    from tcwm_gym.tasks import task_spec

    names = task_spec(wm.task).proprio_names
    if len(names) != int(wm.header["proprio_dim"]):
        raise ValueError(f"the checkpoint's proprio has {wm.header['proprio_dim']} dims, {wm.task}'s names "
                         f"{len(names)}: use --proprio-dims all")
    return position_dims(names)
