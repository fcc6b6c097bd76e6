"""The paper's empirical checks of its assumptions A1, A2 and A4 (Appendix, "empirical checks").

All three read held-out frames only, on the patch-mean-pooled frozen embedding ``x_t`` and
the patch-mean-pooled latent ``z_t``, with fixed seeds:

* **A1 sensitivity** (:func:`sensitivity`): ``||x_a - x_b|| / ||z_a - z_b||`` over pairs of
  nearby frames (the same episode, one model step apart). A tightly concentrated ratio,
  bounded above and away from zero, is the paper's evidence that the map between the two is
  bounded and injective (paper, Lift: median 14.37, 5th / 95th percentile 11.16 / 19.26).
  Pairs whose frames differ in ``x`` but not in ``z`` are counted apart (``zero_dz_fraction``):
  they are exactly what injectivity forbids.
* **A2 geometry** (:func:`geometry`): Spearman and Pearson correlation between the pairwise
  distances ``||z_i - z_j||`` and ``||x_i - x_j||`` over every pair of a seeded sample of
  frames (64 frames, 2 016 pairs; the paper: 0.910 / 0.911 over 2 037 pairs). A latent that
  keeps the embedding's geometry scores near 1; one shuffled across frames scores near 0.
* **A4 partial alignment** (:func:`partial_alignment`): from the by-episode 5-fold ridge probes,
  the R² of ``z^s -> s^p`` and of ``z^c -> s^p``, total and per dimension (paper: z^s 0.592 vs
  0.534 without L_align; per dim 0.0093 vs 0.0035 for z^c).

Example:
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> x = rng.normal(size=(200, 6)); z = 0.5 * x           # a scaled copy: ratio 2 everywhere
    >>> stats, _ = sensitivity(x, z, np.zeros(200, int), gap=1)
    >>> round(stats["median"], 6), round(stats["spread"], 6)
    (2.0, 1.0)
    >>> round(geometry(x, z)[0]["spearman"], 6)
    1.0
"""

from __future__ import annotations

import numpy as np

__all__ = ["A1_MAX_PAIRS", "A2_FRAMES", "sensitivity", "geometry", "partial_alignment", "spearman", "pearson"]

A1_MAX_PAIRS = 4096
"""Pairs of nearby frames scored by A1 at most (a seeded sample when there are more; the paper's 4 096)."""
A2_FRAMES = 64
"""Frames sampled for A2; every pair among them is scored (64 frames: 2 016 pairs)."""


def _stats(ratio: np.ndarray) -> dict[str, float]:
    if not len(ratio):
        nan = float("nan")
        return {"median": nan, "p5": nan, "p95": nan, "spread": nan}
    p5, med, p95 = (float(v) for v in np.percentile(ratio, [5, 50, 95]))
    return {"median": med, "p5": p5, "p95": p95, "spread": p95 / p5 if p5 > 0 else float("inf")}


def sensitivity(x: np.ndarray, z: np.ndarray, episodes: np.ndarray, gap: int, max_pairs: int = A1_MAX_PAIRS,
                seed: int = 0) -> tuple[dict[str, float], np.ndarray]:
    """A1: the distribution of ``||dx|| / ||dz||`` over pairs ``(t, t + gap)`` of one episode.

    Args:
        x: pooled embeddings ``(M, D)``, frames of each episode consecutive and in time order.
        z: pooled latents ``(M, d)`` of the same frames.
        episodes: ``(M,)`` episode id of every frame.
        gap: frames between the two of a pair (the model's frameskip: consecutive model frames).
        max_pairs: seeded sample size when more pairs exist.
        seed: seed of that sample.

    Returns:
        ``({"pairs", "gap", "median", "p5", "p95", "spread" (p95 / p5), "zero_dz_fraction",
        "static_pairs"}, ratios)``; NaN statistics when no pair has distinct frames.
    """
    x, z, episodes = np.asarray(x, np.float64), np.asarray(z, np.float64), np.asarray(episodes)
    if gap < 1 or not len(x) == len(z) == len(episodes):
        raise ValueError(f"sensitivity needs gap >= 1 and x, z, episodes of one length, got gap={gap}, "
                         f"{len(x)}, {len(z)}, {len(episodes)}")
    first = np.flatnonzero(episodes[:-gap] == episodes[gap:]) if len(x) > gap else np.zeros(0, np.int64)
    if len(first) > max_pairs:
        first = np.sort(np.random.default_rng(seed).choice(first, size=max_pairs, replace=False))
    dx = np.linalg.norm(x[first + gap] - x[first], axis=1)
    dz = np.linalg.norm(z[first + gap] - z[first], axis=1)
    # "Equal" is relative to the typical step, so the test does not depend on the latent's scale.
    tol_x = 1e-9 * (np.median(dx) if len(dx) else 0.0)
    tol_z = 1e-9 * (np.median(dz) if len(dz) else 0.0)
    moved = dx > tol_x
    collapsed = moved & (dz <= tol_z)
    ok = moved & ~collapsed
    ratio = dx[ok] / dz[ok]
    out = {"pairs": int(len(first)), "gap": int(gap), **_stats(ratio),
           "zero_dz_fraction": float(collapsed.sum() / moved.sum()) if moved.any() else float("nan"),
           "static_pairs": int((~moved).sum())}
    return out, ratio


def _pdist(a: np.ndarray) -> np.ndarray:
    """Euclidean distances of every pair ``i < j`` of the rows of ``a``."""
    i, j = np.triu_indices(len(a), k=1)
    return np.linalg.norm(a[i] - a[j], axis=1)


def _ranks(v: np.ndarray) -> np.ndarray:
    """Ranks ``0..n-1`` with ties given their average rank (as ``scipy.stats.rankdata - 1``)."""
    order = np.argsort(v, kind="mergesort")
    r = np.empty(len(v))
    r[order] = np.arange(len(v))
    _, inv, counts = np.unique(v, return_inverse=True, return_counts=True)
    return (np.bincount(inv, weights=r) / counts)[inv]


def pearson(a: np.ndarray, b: np.ndarray) -> float:
    """Pearson correlation of two equal-length vectors (NaN when either is constant or too short)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if len(a) < 2 or len(a) != len(b):
        return float("nan")
    a, b = a - a.mean(), b - b.mean()
    den = np.sqrt((a * a).sum() * (b * b).sum())
    return float((a * b).sum() / den) if den > 0 else float("nan")


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Spearman rank correlation (Pearson of the tie-averaged ranks)."""
    return pearson(_ranks(np.asarray(a, np.float64)), _ranks(np.asarray(b, np.float64)))


def geometry(x: np.ndarray, z: np.ndarray, frames: int = A2_FRAMES, seed: int = 0
             ) -> tuple[dict[str, float], tuple[np.ndarray, np.ndarray]]:
    """A2: correlation of pairwise distances in ``z`` and in ``x`` over a seeded sample of frames.

    Args:
        x: pooled embeddings ``(M, D)``.
        z: pooled latents ``(M, d)`` of the same frames.
        frames: frames sampled (all when fewer); every pair among them is scored.
        seed: seed of the sample.

    Returns:
        ``({"frames", "pairs", "spearman", "pearson"}, (dz, dx))`` with the distances per pair.
    """
    x, z = np.asarray(x, np.float64), np.asarray(z, np.float64)
    if len(x) != len(z):
        raise ValueError(f"geometry needs x and z of one length, got {len(x)} and {len(z)}")
    idx = np.sort(np.random.default_rng(seed).choice(len(x), size=min(frames, len(x)), replace=False))
    dz, dx = _pdist(z[idx]), _pdist(x[idx])
    return ({"frames": int(len(idx)), "pairs": int(len(dz)), "spearman": spearman(dz, dx),
             "pearson": pearson(dz, dx)}, (dz, dx))


def partial_alignment(cv: dict[str, dict[str, dict[str, float]]]) -> dict[str, float]:
    """A4: R² of ``z^s -> s^p`` and of ``z^c -> s^p``, total and per latent dim.

    ``cv`` is the ``cv5_by_episode`` probe table (ridge, alpha 1, 5 folds by episode). A real
    task-centric split puts the proprio information in ``z^s`` with far fewer dims, so its
    per-dim R² is well above ``z^c``'s (paper: 0.0093 vs 0.0035 with d_s = 64 of 256);
    ``per_dim_ratio`` is the quotient (NaN unless both are positive).
    """
    out: dict[str, float] = {}
    for block in ("z_s", "z_c"):
        s = cv.get(block, {}).get("proprio")
        r2, dims = (s["r2"], s["dims"]) if s else (float("nan"), 0)
        out[f"{block}_r2"], out[f"{block}_dims"] = r2, int(dims)
        out[f"{block}_r2_per_dim"] = r2 / dims if dims else float("nan")
    zs, zc = out["z_s_r2_per_dim"], out["z_c_r2_per_dim"]
    out["per_dim_ratio"] = zs / zc if zs > 0 and zc > 0 else float("nan")
    return out
