"""Training data for latent diffusion planning: pooled latents, planner windows, IDM pairs.

Every frame of the selected episodes is encoded once from the cached frozen tokens
(``wm.encode_tokens``), pooled over patches and reduced to the planning dims. Windows sit on
the model's frameskip grid: a planner sample is ``z_t`` and its targets
``z_{t + fs}, ..., z_{t + fs * H_p}``; steps past the episode end repeat the last grid frame
(Diffusion Policy's end padding: "stay where the demo ended"). An IDM sample is the pair
``(z_t, z_{t + fs})`` with the ``fs`` env actions taken in between, concatenated.

With ``condition="patches"`` the planner's conditioning rows (``cond``) are every patch of
the frame's latent, flattened (``N * d_z``) and standardised on their own, so where things are
in the image survives; the planned and IDM latents stay the pooled ones.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from tcwm_gym.data.dataset import OfflineDataset
from tcwm_gym.data.embed import EmbeddingCache, embedding_path
from tcwm_gym.evaluation.rollout import encode_episode as encode_patches
from tcwm_gym.world_model.windows import Normalizer, group_actions

__all__ = ["LDPData", "build_ldp_data", "select_episodes", "encode_episode", "pooled", "proprio_ridge", "CONDITIONS"]

CONDITIONS = ("plan", "patches")
"""Planner conditionings: the planned (pooled) latent, or every patch of the frame flattened."""

log = logging.getLogger(__name__)


@dataclass
class LDPData:
    """Flat training arrays; every ``*_idx`` indexes rows of ``latents``."""

    latents: np.ndarray
    """Normalised planning latents of all used frames, float32 ``(F, d)``."""
    latent_norm: Normalizer
    """Standardisation fitted on the planner episodes' latents."""
    now_idx: np.ndarray
    """Current frame of each planner window ``(M,)``."""
    plan_idx: np.ndarray
    """Target frames of each planner window ``(M, H_p)``."""
    lo_idx: np.ndarray
    """Last target frame of each window (earliest 'future' goal) ``(M,)``."""
    end_idx: np.ndarray
    """Final frame of the window's episode ('final' goal) ``(M,)``."""
    pair_idx: np.ndarray
    """IDM latent pairs ``(M2, 2)``."""
    actions: np.ndarray
    """Env actions of each pair, frameskip-concatenated, float32 ``(M2, fs * A)``."""
    summary: dict[str, Any] = field(default_factory=dict)
    """Counts and the success-filter decision, for the metrics."""
    cond: np.ndarray | None = None
    """Normalised conditioning rows of the same frames ``(F, N * d_z)`` (``None``: ``latents``)."""
    cond_norm: Normalizer | None = None
    """Standardisation of ``cond``, fitted on the planner episodes."""
    readout: np.ndarray | None = None
    """``proprio_readout="append"``: ridge readout ``(d + 1, P')`` of the standardised proprio, appended to the
    pooled latent before standardisation; ``"metric"``: the map ``(d, d)`` applied to the standardised latent;
    ``None``: the pooled latent alone."""


def select_episodes(ds: OfflineDataset) -> tuple[np.ndarray, bool]:
    """Positions of the successful episodes, and whether a success filter was applied.

    Datasets whose task records no success (``success is None`` everywhere) use every episode.

    Raises:
        ValueError: success is recorded but no episode succeeded.
    """
    succ = [ds.episode_attrs(i)["success"] for i in range(len(ds))]
    if all(s is None for s in succ):
        log.warning("%s records no episode success; training LDP on all %d episodes", ds.path, len(ds))
        return np.arange(len(ds)), False
    idx = np.array([i for i, s in enumerate(succ) if s], dtype=np.int64)
    if idx.size == 0:
        raise ValueError(f"{ds.path} has no successful episode to learn a planner from; collect demonstrations "
                         "(e.g. the scripted policy) first")
    return idx, True


def encode_episode(wm: Any, tokens: np.ndarray, proprio: np.ndarray, dims: np.ndarray) -> np.ndarray:
    """Pooled planning latents ``(T, d)`` of one episode's cached tokens ``(T, N, D)``."""
    return pooled(encode_patches(wm, tokens, proprio), dims)


def pooled(z: torch.Tensor, dims: np.ndarray) -> np.ndarray:
    """Per-patch latents ``(T, N, d_z)`` -> pooled planning latents ``(T, d)`` (mean over patches, ``dims``)."""
    return z.mean(dim=-2)[:, torch.as_tensor(dims)].cpu().numpy().astype(np.float32)


READOUT_RIDGE = 1e-3
"""Ridge strength of the proprio readout, per fitted frame (the latent is well conditioned: R^2 ~ 0.9-1)."""


def proprio_ridge(x: np.ndarray, proprio: np.ndarray, ridge: float = READOUT_RIDGE) -> np.ndarray:
    """Ridge weights ``(d, P')`` from centred latents ``x (F, d)`` to the standardised non-constant proprio dims."""
    y = np.asarray(proprio, np.float64)
    keep = y.std(0) > 1e-4
    y = (y[:, keep] - y[:, keep].mean(0)) / y[:, keep].std(0)  # centred: the map of centred latents needs no bias
    return np.linalg.solve(x.T @ x + ridge * len(x) * np.eye(x.shape[1]), x.T @ y)


def fit_readout(latents: np.ndarray, proprio: np.ndarray) -> np.ndarray:
    """Ridge map ``(d + 1, P')`` from pooled latents ``(F, d)`` to standardised proprio ``(F, P)``.

    The ridge acts on standardised latents (so its strength is scale-free) and the map is returned
    in raw latent units: ``f @ W[:-1] + W[-1]``. Constant proprio dims (std < 1e-4 over the frames)
    are dropped: they would be constant features.
    """
    x = np.asarray(latents, np.float64)
    mu, sd = x.mean(0), np.maximum(x.std(0), 1e-6)
    w_raw = proprio_ridge((x - mu) / sd, proprio) / sd[:, None]
    return np.vstack([w_raw, -(mu @ w_raw)[None]]).astype(np.float32)


def fit_metric(latents: np.ndarray, proprio: np.ndarray) -> np.ndarray:
    """Symmetric map ``T = (I + W W^T)^(1/2)`` ``(d, d)`` of standardised latents ``(F, d)``.

    ``W`` is the ridge readout of the standardised proprio from the standardised latent, so
    ``|s T|^2 = |s|^2 + |s W|^2``: a squared distance between mapped latents is the latent's plus the
    predicted proprio's. Unlike appending the readout (a rank-``d`` set in ``d + P`` dims whose extra
    noise the planner cannot tell from the signal) it keeps ``d`` full-rank dims.
    """
    x = np.asarray(latents, np.float64)
    w = proprio_ridge(x - x.mean(0), proprio)
    vals, vecs = np.linalg.eigh(w @ w.T)
    return ((vecs * np.sqrt(1.0 + np.clip(vals, 0.0, None))) @ vecs.T).astype(np.float32)


def with_metric(f: Any, metric: np.ndarray | None) -> Any:
    """Standardised latents ``(..., d)`` mapped by :func:`fit_metric`'s ``T`` (unchanged for None)."""
    if metric is None:
        return f
    if isinstance(f, torch.Tensor):
        return f @ torch.as_tensor(metric, dtype=f.dtype, device=f.device)
    return (np.asarray(f, np.float32) @ metric).astype(np.float32)


READOUTS = ("none", "append", "metric")
"""How the proprio readout enters the planning latent (:attr:`agents.ldp.LDPConfig.proprio_readout`)."""


def with_readout(f: Any, readout: np.ndarray | None) -> Any:
    """Pooled latents ``(..., d)`` with the proprio readout appended: ``(..., d + P')`` (unchanged for None)."""
    if readout is None:
        return f
    if isinstance(f, torch.Tensor):
        w = torch.as_tensor(readout, dtype=f.dtype, device=f.device)
        return torch.cat([f, f @ w[:-1] + w[-1]], dim=-1)
    f = np.asarray(f, np.float32)
    return np.concatenate([f, f @ readout[:-1] + readout[-1]], axis=-1).astype(np.float32)


def _open(dataset: Any, cache: Any, wm: Any) -> tuple[OfflineDataset, EmbeddingCache, bool]:
    ds = dataset if isinstance(dataset, OfflineDataset) else OfflineDataset(dataset)
    if isinstance(cache, EmbeddingCache):
        return ds, cache, False
    path = Path(cache) if cache is not None else embedding_path(ds.path, wm.header["encoder"]["name"])
    ec = EmbeddingCache(path, ds)
    if (ec.num_tokens, ec.dim) != (wm.num_tokens, int(wm.header["token_dim"])):
        ec.close()
        raise ValueError(f"cache {path} holds {ec.num_tokens}x{ec.dim} tokens but the world model was trained on "
                         f"{wm.num_tokens}x{wm.header['token_dim']}; pass the cache of the model's encoder")
    return ds, ec, True


def build_ldp_data(wm: Any, dataset: Any, cache: Any, dims: np.ndarray, horizon: int,
                   idm_all_episodes: bool = False, condition: str = "plan",
                   norms: tuple[Normalizer, Normalizer | None] | None = None,
                   proprio_readout: str = "none", readout: np.ndarray | None = None) -> LDPData:
    """Encode the selected episodes and index planner windows and IDM pairs at ``wm.frameskip``.

    ``condition="patches"`` also builds the per-patch conditioning rows (``cond``). ``norms``
    (latent, patch standardisation) replaces the ones fitted here: a trained planner's own, so
    held-out data is scaled as its training data was. ``proprio_readout="append"`` appends a ridge
    readout of the standardised proprio (fitted on the planner episodes) to the pooled latents,
    ``"metric"`` maps the standardised latents by :func:`fit_metric`; ``readout`` is a trained planner's
    own (then it is applied, not fitted).
    """
    if proprio_readout not in READOUTS:
        raise ValueError(f"proprio_readout={proprio_readout!r}; use one of {', '.join(READOUTS)}")
    if condition not in CONDITIONS:
        raise ValueError(f"condition={condition!r}; use 'plan' or 'patches'")
    patches = condition == "patches"
    ds, ec, owned = _open(dataset, cache, wm)
    try:
        plan_eps, filtered = select_episodes(ds)
        idm_eps = np.arange(len(ds)) if idm_all_episodes else plan_eps
        used = np.union1d(plan_eps, idm_eps)
        fs = int(wm.frameskip)
        lat, flat, acts, start, prop = {}, {}, {}, {}, {}
        offset = 0
        for i in used:
            ep = ds.episode(int(i), keys=("proprio", "actions"))
            z = encode_patches(wm, ec.tokens(ds.names[int(i)]), ep["proprio"])
            lat[i] = pooled(z, dims)
            flat[i] = z.flatten(1).cpu().numpy().astype(np.float32) if patches else None
            acts[i], start[i], prop[i] = ep["actions"].astype(np.float32), offset, ep["proprio"]
            offset += len(lat[i])
    finally:
        if owned:
            ec.close()
        if not isinstance(dataset, OfflineDataset):
            ds.close()
    now, plan, lo, end, pairs, pair_acts = [], [], [], [], [], []
    steps = fs * np.arange(1, horizon + 1)
    for i in plan_eps:
        n = len(lat[i])
        for t in range(0, n - fs):  # at least one full model step ahead
            grid = t + steps
            grid = np.where(grid <= n - 1, grid, t + fs * ((n - 1 - t) // fs))  # pad with the last grid frame
            now.append(start[i] + t)
            plan.append(start[i] + grid)
            lo.append(start[i] + grid[-1])
            end.append(start[i] + n - 1)
    for i in idm_eps:
        n = len(lat[i])
        for t in range(0, n - fs):
            pairs.append((start[i] + t, start[i] + t + fs))
            pair_acts.append(group_actions(acts[i], t, fs, 1)[0])
    if not now:
        raise ValueError(f"no episode of {ds.path} is longer than frameskip={fs} steps; collect longer episodes")
    plan_prop = np.concatenate([prop[i] for i in plan_eps])
    if proprio_readout == "append":
        if readout is None:
            readout = fit_readout(np.concatenate([lat[i] for i in plan_eps]), plan_prop)
        lat = {i: with_readout(v, readout) for i, v in lat.items()}
    raw = np.concatenate([lat[i] for i in used])
    norm = Normalizer.fit(np.concatenate([lat[i] for i in plan_eps])) if norms is None else norms[0]
    metric = None
    if proprio_readout == "metric":
        metric = readout if readout is not None else fit_metric(norm(np.concatenate([lat[i] for i in plan_eps])),
                                                                plan_prop)
    cond, cond_norm = None, None
    if patches:
        if norms is None:
            fit = Normalizer.fit(np.concatenate([flat[i] for i in plan_eps]))
            # Background patches barely change; unit-scaling them would turn encoder noise into
            # features as large as the arm's, so no dim is scaled up beyond the median dim.
            cond_norm = Normalizer(fit.mean, np.maximum(fit.std, np.median(fit.std)).astype(np.float32))
        else:
            cond_norm = norms[1]
        cond = np.asarray(cond_norm(np.concatenate([flat[i] for i in used])), np.float32)
    summary = {"episodes": int(len(plan_eps)), "episodes_total": int(len(ds)), "idm_episodes": int(len(idm_eps)),
               "success_filter": filtered, "planner_windows": len(now), "idm_pairs": len(pairs)}
    return LDPData(latents=np.asarray(with_metric(norm(raw), metric), np.float32), latent_norm=norm,
                   now_idx=np.asarray(now, np.int64), plan_idx=np.asarray(plan, np.int64).reshape(-1, horizon),
                   lo_idx=np.asarray(lo, np.int64), end_idx=np.asarray(end, np.int64),
                   pair_idx=np.asarray(pairs, np.int64).reshape(-1, 2),
                   actions=np.asarray(pair_acts, np.float32).reshape(len(pairs), -1), summary=summary,
                   cond=cond, cond_norm=cond_norm, readout=readout if metric is None else metric)
