"""Metric functions of ``tcwm eval``: normalised latent error, latent utilisation, SSIM / PSNR.

All functions take numpy arrays and return plain floats (NaN where a metric is undefined),
so their results can go straight into JSON / CSV.

Example:
    >>> import numpy as np
    >>> z = np.random.default_rng(0).normal(size=(500, 4, 8))
    >>> var = latent_variance(z)
    >>> normalized_mse(z, z, var)
    0.0
    >>> round(normalized_mse(np.broadcast_to(z.mean(0), z.shape), z, var), 6)
    1.0
"""

from __future__ import annotations

import numpy as np
import torch

from tcwm_gym.world_model.losses import effective_rank

__all__ = ["latent_variance", "normalized_mse", "latent_utilisation", "ssim", "psnr", "COLLAPSE_STD"]

COLLAPSE_STD = 1e-3
"""A pooled latent dim whose std over the validation frames is below this counts as collapsed."""


def latent_variance(z: np.ndarray) -> float:
    """Mean per-dimension variance of samples ``z`` ``(M, ...)`` over the sample axis.

    Every trailing position (patch x channel for ``(M, N, d)`` latents) is one dimension, so
    predicting each dimension's mean scores a normalised MSE of exactly 1.
    """
    z = np.asarray(z, dtype=np.float64)
    if z.shape[0] < 2:
        return float("nan")
    return float(z.reshape(z.shape[0], -1).var(axis=0).mean())


def normalized_mse(pred: np.ndarray, target: np.ndarray, variance: float) -> float:
    """``mean((pred - target)^2) / variance``: 0 for a perfect predictor, 1 for predicting the mean.

    Args:
        pred: predictions, same shape as ``target``.
        target: true values.
        variance: the target's mean per-dim variance (:func:`latent_variance` of the reference set),
            which makes errors of different latent spaces comparable.
    """
    pred, target = np.asarray(pred, dtype=np.float64), np.asarray(target, dtype=np.float64)
    if pred.shape != target.shape:
        raise ValueError(f"pred {pred.shape} and target {target.shape} must have one shape")
    if target.size == 0 or not np.isfinite(variance) or variance <= 0:
        return float("nan")
    return float(np.mean((pred - target) ** 2) / variance)


def latent_utilisation(pooled: np.ndarray, threshold: float = COLLAPSE_STD) -> dict[str, float]:
    """Effective rank and per-dimension spread of pooled latents ``(M, d)`` (the anti-collapse panel).

    Returns:
        ``effective_rank`` (of the centred samples, i.e. of their spread), ``effective_rank_uncentered``,
        ``dim``, ``std_min`` / ``std_median`` / ``std_max`` over dims and ``collapsed_fraction``
        (dims with std < ``threshold``).
    """
    x = np.asarray(pooled, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] < 2:
        raise ValueError(f"latent_utilisation needs (M >= 2, d) samples, got shape {x.shape}")
    std = x.std(axis=0)
    t = torch.from_numpy(x)
    return {
        "dim": int(x.shape[1]),
        "samples": int(x.shape[0]),
        "effective_rank": effective_rank(t, center=True),
        "effective_rank_uncentered": effective_rank(t, center=False),
        "std_min": float(std.min()),
        "std_median": float(np.median(std)),
        "std_max": float(std.max()),
        "collapsed_fraction": float(np.mean(std < threshold)),
        "collapse_threshold": float(threshold),
    }


def _box_mean(x: np.ndarray, win: int) -> np.ndarray:
    """Mean over every ``win x win`` window fully inside ``x`` ``(B, H, W, C)`` (integral image)."""
    c = np.cumsum(np.cumsum(x, axis=1), axis=2)
    c = np.pad(c, ((0, 0), (1, 0), (1, 0), (0, 0)))
    s = c[:, win:, win:] - c[:, :-win, win:] - c[:, win:, :-win] + c[:, :-win, :-win]
    return s / float(win * win)


def ssim(a: np.ndarray, b: np.ndarray, win: int = 7, data_range: float = 255.0) -> np.ndarray:
    """SSIM per image of uint8 (or float) frames ``(B, H, W, 3)``; returns ``(B,)``.

    The same definition as ``skimage.metrics.structural_similarity(..., channel_axis=-1,
    data_range=255)`` with its defaults (uniform 7x7 window, K1 = 0.01, K2 = 0.03, sample
    covariance, mean over the windows that lie inside the image and over channels); the
    tests check the two agree. Vectorised over the batch, which is ~50x faster than calling
    skimage per frame and gives the same numbers whether or not scikit-image is installed.
    """
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 4:
        raise ValueError(f"ssim needs two (B, H, W, C) arrays of one shape, got {a.shape} and {b.shape}")
    win = min(win, a.shape[1], a.shape[2])
    win -= 1 - win % 2  # odd window, as skimage requires
    if win < 1:
        return np.full(a.shape[0], np.nan)
    n = win * win
    cov_norm = n / (n - 1) if n > 1 else 1.0
    ux, uy = _box_mean(a, win), _box_mean(b, win)
    vx = cov_norm * (_box_mean(a * a, win) - ux * ux)
    vy = cov_norm * (_box_mean(b * b, win) - uy * uy)
    vxy = cov_norm * (_box_mean(a * b, win) - ux * uy)
    c1, c2 = (0.01 * data_range) ** 2, (0.03 * data_range) ** 2
    s = ((2 * ux * uy + c1) * (2 * vxy + c2)) / ((ux * ux + uy * uy + c1) * (vx + vy + c2))
    return s.reshape(s.shape[0], -1).mean(axis=1)


def psnr(a: np.ndarray, b: np.ndarray, data_range: float = 255.0) -> np.ndarray:
    """PSNR in dB per image ``(B, ...)``; identical images are capped at 100 dB (keeps means finite)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"psnr needs two arrays of one shape, got {a.shape} and {b.shape}")
    mse = ((a - b) ** 2).reshape(a.shape[0], -1).mean(axis=1)
    floor = data_range ** 2 / 1e10  # 100 dB
    return 10.0 * np.log10(data_range ** 2 / np.maximum(mse, floor))
