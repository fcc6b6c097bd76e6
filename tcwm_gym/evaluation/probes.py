"""Linear probes: ridge regression from latents to ground-truth state, scored by R².

The probe is closed-form ridge on *standardised* features (each feature centred and scaled
by its training mean / std; constant features become zero) with a *fixed* ``alpha = 1.0``,
the protocol of the paper's A4 check (5-fold CV, ridge ``alpha=1``). Standardising first
makes one alpha mean the same for latents of any scale, so methods compare. Targets are
centred (the intercept is their training mean) and left in their units.

R² is computed per target dimension on the test set (against the test mean) and averaged
uniformly over dimensions, like scikit-learn's ``r2_score``; dimensions that are constant on
the test set have no R² and are left out (NaN when all are).

Example:
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> x = rng.normal(size=(400, 5)); y = x @ rng.normal(size=(5, 2))
    >>> probe = RidgeProbe.fit(x[:300], y[:300])
    >>> r2_score(y[300:], probe.predict(x[300:])) > 0.99
    True
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["RidgeProbe", "r2_score", "r2_per_dim", "mean_r2", "rmse", "episode_folds", "heldout_probe", "cv_probe", "ALPHA", "FOLDS"]

ALPHA = 1.0
"""Ridge penalty on standardised features."""
FOLDS = 5
"""Folds of the by-episode cross-validation."""


@dataclass
class RidgeProbe:
    """A fitted ridge map ``y = ((x - x_mean) / x_std) @ weight + y_mean``."""

    x_mean: np.ndarray
    x_std: np.ndarray
    y_mean: np.ndarray
    weight: np.ndarray

    @classmethod
    def fit(cls, x: np.ndarray, y: np.ndarray, alpha: float = ALPHA) -> "RidgeProbe":
        """Closed-form ridge on standardised ``x`` ``(M, d)`` to ``y`` ``(M, k)``."""
        x, y = _as2d(x), _as2d(y)
        if x.shape[0] != y.shape[0] or x.shape[0] < 1 or x.shape[1] < 1:
            raise ValueError(f"ridge needs x (M, d>=1) and y (M, k) with M >= 1, got {x.shape} and {y.shape}")
        if alpha <= 0:
            raise ValueError(f"alpha={alpha} must be > 0")
        mu, sd = x.mean(0), x.std(0)
        sd = np.where(sd > 1e-8, sd, 1.0)  # constant features -> 0 after centring
        xs = (x - mu) / sd
        ym = y.mean(0)
        yc = y - ym
        m, d = xs.shape
        if m >= d:
            w = np.linalg.solve(xs.T @ xs + alpha * np.eye(d), xs.T @ yc)
        else:  # dual form: an (M, M) system when there are fewer samples than features
            w = xs.T @ np.linalg.solve(xs @ xs.T + alpha * np.eye(m), yc)
        return cls(mu, sd, ym, w)

    def predict(self, x: np.ndarray) -> np.ndarray:
        """Predictions ``(M, k)`` for features ``(M, d)``."""
        x = _as2d(x)
        if x.shape[1] != self.weight.shape[0]:
            raise ValueError(f"probe was fitted on {self.weight.shape[0]} features, got {x.shape[1]}")
        return ((x - self.x_mean) / self.x_std) @ self.weight + self.y_mean


def _as2d(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    return a[:, None] if a.ndim == 1 else a.reshape(a.shape[0], -1)


def r2_per_dim(y: np.ndarray, y_hat: np.ndarray) -> np.ndarray:
    """``1 - SS_res / SS_tot`` of each target dim against its test mean; NaN for constant dims.

    Raises:
        ValueError: ``y`` and ``y_hat`` differ in shape.
    """
    y, y_hat = _as2d(y), _as2d(y_hat)
    if y.shape != y_hat.shape:
        raise ValueError(f"y {y.shape} and y_hat {y_hat.shape} must have one shape")
    if y.shape[0] < 2:
        return np.full(y.shape[1], np.nan)
    ss_tot = ((y - y.mean(0)) ** 2).sum(0)
    ss_res = ((y - y_hat) ** 2).sum(0)
    keep = ss_tot > 1e-12 * y.shape[0]
    out = np.full(y.shape[1], np.nan)
    out[keep] = 1.0 - ss_res[keep] / ss_tot[keep]
    return out


def mean_r2(per_dim: np.ndarray) -> float:
    """Uniform mean of per-dim R² over the dims that have one (NaN when none do)."""
    per_dim = np.asarray(per_dim, dtype=np.float64)
    return float(np.nanmean(per_dim)) if np.isfinite(per_dim).any() else float("nan")


def r2_score(y: np.ndarray, y_hat: np.ndarray) -> float:
    """Uniform mean over non-constant target dims of ``1 - SS_res / SS_tot`` (NaN if none)."""
    return mean_r2(r2_per_dim(y, y_hat))


def rmse(y: np.ndarray, y_hat: np.ndarray) -> float:
    """Root mean squared error over all entries, in the target's units (NaN when empty)."""
    y, y_hat = _as2d(y), _as2d(y_hat)
    return float(np.sqrt(np.mean((y - y_hat) ** 2))) if y.size else float("nan")


def episode_folds(episodes: np.ndarray, k: int = FOLDS, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """K folds that split by episode: no episode has frames on both sides of any fold.

    Args:
        episodes: ``(M,)`` episode id of every sample.
        k: folds; fewer (one per episode) when there are fewer than ``k`` episodes.
        seed: seed of the assignment of episodes to folds.

    Returns:
        ``[(train_rows, test_rows), ...]``; empty when there are fewer than 2 episodes.
    """
    episodes = np.asarray(episodes)
    ids = np.unique(episodes)
    k = min(int(k), len(ids))
    if k < 2:
        return []
    perm = np.random.default_rng(seed).permutation(ids)
    folds = []
    for test_ids in np.array_split(perm, k):
        test = np.isin(episodes, test_ids)
        folds.append((np.flatnonzero(~test), np.flatnonzero(test)))
    return folds


def heldout_probe(x_train: np.ndarray, y_train: np.ndarray, x_test: np.ndarray, y_test: np.ndarray,
                  alpha: float = ALPHA) -> dict[str, float]:
    """Fit on one set, score on another: ``{"r2", "r2_per_dim", "rmse", "dims", "n_train", "n_test"}``."""
    probe = RidgeProbe.fit(x_train, y_train, alpha)
    pred = probe.predict(x_test)
    return {"r2": r2_score(y_test, pred), "r2_per_dim": r2_per_dim(y_test, pred).tolist(),
            "rmse": rmse(y_test, pred), "dims": int(_as2d(x_train).shape[1]),
            "n_train": int(len(x_train)), "n_test": int(len(x_test))}


def cv_probe(x: np.ndarray, y: np.ndarray, episodes: np.ndarray, k: int = FOLDS, seed: int = 0,
             alpha: float = ALPHA) -> dict[str, float]:
    """By-episode K-fold CV of the probe: mean / std over folds of R² and mean RMSE.

    Returns:
        ``{"r2", "r2_std", "rmse", "folds", "dims", "n"}`` (NaN scores with fewer than 2 episodes).
    """
    r2s, errs = [], []
    for tr, te in episode_folds(episodes, k, seed):
        probe = RidgeProbe.fit(x[tr], y[tr], alpha)
        pred = probe.predict(x[te])
        r2s.append(r2_score(y[te], pred))
        errs.append(rmse(y[te], pred))
    r2a = np.asarray([r for r in r2s if np.isfinite(r)])
    return {"r2": float(r2a.mean()) if len(r2a) else float("nan"),
            "r2_std": float(r2a.std()) if len(r2a) else float("nan"),
            "rmse": float(np.mean(errs)) if errs else float("nan"),
            "folds": len(r2s), "dims": int(_as2d(x).shape[1]), "n": int(len(x))}
