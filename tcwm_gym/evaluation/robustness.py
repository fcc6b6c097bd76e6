"""The robustness check: the held-out rollouts again, from perturbed input frames (paper claim C6).

For each condition (``clean``, then each of :data:`~tcwm_gym.evaluation.perturb.PERTURBATIONS`)
the very same validation windows are rolled out, but the model's *history* frames are taken
from the dataset's rendered frames, perturbed (or not), and re-encoded by the checkpoint's
frozen encoder. Everything the rollout is scored against stays clean: target latents come from
the cached tokens, decoded frames are compared with the true frames, and the proprio probe is
the one fitted on clean training latents. So a drop measures how much a corrupted input hurts
the prediction, nothing else.

Reported per condition and horizon: latent NMSE, decoded-image SSIM and proprio R² (of the
probe applied to predicted latents); and per perturbation the relative change of each metric's
mean over horizons, ``(perturbed - clean) / |clean|`` (negative: SSIM or R² fell; positive: NMSE
rose; dividing by ``|clean|`` keeps the sign meaningful for a negative R²). The paper reports an
SSIM change of -2.5 % for TC-WM vs -4.8 % for DINO-WM under noise on Lift.

The ``clean`` condition re-encodes the frames too, so it carries any difference between the
cached tokens and the encoder as loaded now; ``clean_token_max_abs_diff`` reports it (about 0
when the cache was made by this encoder at this image size).

Example:
    >>> res = robustness_check(wm, ds, emb, val_idx, by_ep, horizons=10, probes=probes)  # doctest: +SKIP
    >>> sorted(res["relative_change"]["noise"])                                           # doctest: +SKIP
    ['latent_nmse', 'proprio_r2', 'ssim']
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from tcwm_gym.data.dataset import OfflineDataset
from tcwm_gym.data.embed import EmbeddingCache
from tcwm_gym.errors import CheckpointError
from tcwm_gym.evaluation.heldout import Window
from tcwm_gym.evaluation.perturb import PERTURBATIONS, perturb_frames
from tcwm_gym.evaluation.probes import RidgeProbe
from tcwm_gym.evaluation.rollout import ValidationPass, nanmean, rollout_table
from tcwm_gym.world_model.api import TCWMWorldModel

__all__ = ["CONDITIONS", "METRICS", "robustness_check", "relative_change"]

CONDITIONS = ("clean",) + PERTURBATIONS
"""Input conditions of the check, the clean reference first."""
METRICS = ("latent_nmse", "ssim", "proprio_r2")
"""Metrics whose relative change is reported."""
ENCODE_CHUNK = 128


class _Reencoder:
    """Perturb, encode and project history frames; tracks how far clean tokens are from the cache."""

    def __init__(self, wm: TCWMWorldModel, ds: OfflineDataset, emb: EmbeddingCache, kind: str, seed: int) -> None:
        self.wm, self.ds, self.emb, self.kind, self.seed = wm, ds, emb, kind, int(seed)
        self.max_diff = 0.0
        self.example: np.ndarray | None = None

    def __call__(self, episode: int, idx: np.ndarray, frames: np.ndarray, proprio: np.ndarray) -> torch.Tensor:
        # One stream per (seed, episode, condition): the same frames get the same perturbation
        # however many windows share them, and on every run.
        rng = np.random.default_rng([self.seed, int(episode), CONDITIONS.index(self.kind)])
        shown = perturb_frames(frames, "none" if self.kind == "clean" else self.kind, rng)
        if self.example is None:
            self.example = shown[0]
        tokens = torch.cat([self.wm.encoder.encode(shown[s : s + ENCODE_CHUNK]).float()
                            for s in range(0, len(shown), ENCODE_CHUNK)])
        if self.kind == "clean":
            cached = torch.from_numpy(np.asarray(self.emb.tokens(self.ds.names[episode])[idx], np.float32))
            self.max_diff = max(self.max_diff, float((tokens.cpu() - cached).abs().max()))
        return self.wm.encode_tokens(tokens.to(self.wm.device), proprio)


def relative_change(perturbed: list[float], clean: list[float]) -> float:
    """``(mean(perturbed) - mean(clean)) / |mean(clean)|`` over the horizons both define (NaN when clean is ~0)."""
    p, c = np.asarray(perturbed, np.float64), np.asarray(clean, np.float64)
    ok = np.isfinite(p) & np.isfinite(c)
    if not ok.any() or abs(c[ok].mean()) < 1e-12:
        return float("nan")
    return float((p[ok].mean() - c[ok].mean()) / abs(c[ok].mean()))


def robustness_check(wm: TCWMWorldModel, ds: OfflineDataset, emb: EmbeddingCache, val_idx: np.ndarray,
                     by_ep: dict[int, list[Window]], horizons: int, probes: dict[str, RidgeProbe], seed: int = 0,
                     progress: bool = False) -> dict[str, Any]:
    """Roll the validation windows out under each input condition and compare with the clean one.

    Args:
        wm: the model, loaded *with* its frozen encoder.
        ds: the dataset (its rendered frames are perturbed).
        emb: its token cache (the clean targets).
        val_idx: validation episode indices, in the order ``by_ep`` refers to.
        by_ep: the windows, as :func:`~tcwm_gym.evaluation.heldout.windows_by_episode` gives them.
        horizons: K, the longest horizon.
        probes: state probes fitted on clean training latents (``"proprio"`` is required).
        seed: seed of the perturbations.
        progress: show progress bars.

    Returns:
        ``{"conditions": {cond: {"n_windows", "latent_nmse", "ssim", "proprio_r2"} per horizon},
        "relative_change": {perturbation: {metric: change}}, "mean_over_horizons": {cond: {metric}},
        "clean_token_max_abs_diff", "seed", "examples": {cond: uint8 frame}}``.

    Raises:
        CheckpointError: the model was loaded without its encoder.
    """
    if wm.encoder is None:
        raise CheckpointError("the robustness check re-encodes frames: load the model with its encoder "
                              "(load_world_model(..., load_encoder=True))")
    conditions: dict[str, dict[str, Any]] = {}
    examples: dict[str, np.ndarray] = {}
    token_diff = float("nan")
    for kind in CONDITIONS:
        enc = _Reencoder(wm, ds, emb, kind, seed)
        val = ValidationPass(wm, horizons, by_ep, set(), reencode=enc)
        val.run(ds, emb, val_idx, progress)
        table = rollout_table(val, probes)
        conditions[kind] = {"n_windows": table["n_windows"], "latent_nmse": table["latent_nmse"],
                            "ssim": table["ssim"], "proprio_r2": table["state_r2"]["proprio"]}
        if enc.example is not None:
            examples[kind] = enc.example
        if kind == "clean":
            token_diff = enc.max_diff
    clean = conditions["clean"]
    return {
        "seed": int(seed), "conditions": conditions,
        "mean_over_horizons": {c: {m: nanmean(v[m]) for m in METRICS} for c, v in conditions.items()},
        "relative_change": {p: {m: relative_change(conditions[p][m], clean[m]) for m in METRICS}
                            for p in PERTURBATIONS},
        "clean_token_max_abs_diff": token_diff, "examples": examples,
    }
