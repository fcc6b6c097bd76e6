"""``tcwm eval``: held-out evaluation of a trained world model on its validation episodes.

Only the validation episodes recorded in the checkpoint are scored (:mod:`.heldout`); the
training episodes only fit the linear probes that read state out of latents (the
``train_to_val`` probes and the rollout state error). The paper's probe table is reported
separately as a by-episode 5-fold CV over *all* episodes (``cv5_by_episode``), clearly
named, because its folds train on validation episodes too.

In order, :func:`evaluate` (1) streams the validation episodes and rolls the model out open
loop (:mod:`.rollout`), (2) fits the probes, (3) runs the paper's assumption checks A1, A2
and A4 (:mod:`.checks`), (4) with ``robustness=True`` re-runs the rollouts from perturbed
input frames (:mod:`.robustness`; this loads the checkpoint's frozen encoder), and (5) writes
everything (:mod:`.report`) to ``out_dir`` (default ``<checkpoint dir>/eval``):
``metrics.json``, ``rollout.csv``, ``probes.csv``, ``rollout_strip.png``, ``rollout_error.png``,
``latent_std.png``, ``assumption_checks.png``, ``training_curves.png`` (when the run's
``log.csv`` is next to the checkpoint) and, with ``robustness``, ``robustness.csv`` and
``robustness.png``.

Example:
    >>> m = evaluate("runs/wall-tcwm-s0/best.safetensors", "data/wall.h5")   # doctest: +SKIP
    >>> m["summary"]["latent_nmse_h1"], m["summary"]["a2_geometry"]["spearman"]  # doctest: +SKIP
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np
import torch

from tcwm_gym.data.dataset import OfflineDataset
from tcwm_gym.data.embed import EmbeddingCache, embedding_path
from tcwm_gym.evaluation.checks import geometry, partial_alignment, sensitivity
from tcwm_gym.evaluation.heldout import check_cache, select_windows, split_of, train_frames, windows_by_episode
from tcwm_gym.evaluation.metrics import latent_utilisation
from tcwm_gym.evaluation.probes import ALPHA, FOLDS, RidgeProbe, cv_probe, heldout_probe
from tcwm_gym.evaluation.proprio_dims import proprio_dim_table
from tcwm_gym.evaluation.report import FigureInputs, plain, write_outputs
from tcwm_gym.evaluation.robustness import robustness_check
from tcwm_gym.evaluation.rollout import ValidationPass, nanmean, rollout_table
from tcwm_gym.tasks.registry import task_spec
from tcwm_gym.world_model.api import TCWMWorldModel, load_world_model

__all__ = ["evaluate", "feature_sets"]

log = logging.getLogger(__name__)


def evaluate(checkpoint: str | Path, dataset: str | Path, cache: str | Path | None = None,
             out_dir: str | Path | None = None, horizons: int = 10, max_windows: int = 256, seed: int = 0,
             progress: bool = True, probe_frames: int = 20000, device: str = "cpu",
             figures: bool = True, robustness: bool = False, encoder_path: str | Path | None = None) -> dict[str, Any]:
    """Evaluate ``checkpoint`` on the validation episodes of ``dataset``; write metrics and figures.

    Args:
        checkpoint: a ``.safetensors`` checkpoint written by ``tcwm train``.
        dataset: the dataset it was trained on.
        cache: its token cache (default ``<dataset>.<encoder>.emb.h5``).
        out_dir: output folder (default ``<checkpoint dir>/eval``).
        horizons: open-loop horizons ``1..K`` in model steps (each ``frameskip`` env steps).
        max_windows: validation windows rolled out (a seeded uniform sample of all that fit horizon 1).
        seed: seed of the window sample, the probe-frame sample, the CV folds, the A1 / A2
            frame samples and the robustness perturbations.
        progress: show progress bars.
        probe_frames: cap on training frames (seeded sample, spread over episodes) used to fit probes.
        device: torch device of the model.
        figures: also draw the PNG figures (the JSON / CSV files are always written).
        robustness: also re-run the rollouts from noisy and colour-jittered input frames; this
            loads the checkpoint's frozen encoder (without it the encoder is never loaded).
        encoder_path: local weights of that encoder (a DINOv2 folder or an EfficientNet ``.pth``)
            when they are not in their default place; used with ``robustness`` only.

    Returns:
        The metrics (also in ``metrics.json``); undefined values are NaN here and ``null`` in the file.

    Raises:
        ValueError: dataset / checkpoint / cache that do not belong together, or bad arguments.
        WeightsNotFoundError: ``robustness`` and the encoder's weights are not on this machine.
    """
    if horizons < 1 or max_windows < 1 or probe_frames < 1:
        raise ValueError(f"horizons={horizons}, max_windows={max_windows}, probe_frames={probe_frames} must be >= 1")
    checkpoint = Path(checkpoint)
    wm = load_world_model(checkpoint, load_encoder=robustness, device=device,
                          encoder_path=encoder_path if robustness else None)
    out = Path(out_dir) if out_dir is not None else checkpoint.parent / "eval"
    cache_path = Path(cache) if cache is not None else embedding_path(dataset, wm.header["encoder"]["name"])
    with OfflineDataset(dataset) as ds, torch.inference_mode():
        train_idx, val_idx = split_of(wm.header, ds, checkpoint)
        with EmbeddingCache(cache_path, dataset=ds) as emb:
            check_cache(wm.header, emb)
            # The validation pass: held-out frames and open-loop rollouts.
            rng = np.random.default_rng(seed)
            windows = select_windows(ds.lengths[val_idx], wm.cfg.num_hist, wm.frameskip, horizons, max_windows, rng)
            strip = sorted(range(len(windows)), key=lambda w: -windows[w][2])[:2]
            by_ep = windows_by_episode(windows)
            val = ValidationPass(wm, horizons, by_ep, set(strip))
            val.run(ds, emb, val_idx, progress)
            train = train_frames(wm, ds, emb, train_idx, probe_frames, rng, progress)
            # Probes fitted on clean training latents; the rollout table and robustness reuse them.
            z_t, tok_t, y_t, ep_t = train.arrays()
            state_probes = {g: RidgeProbe.fit(z_t, y_t[g]) for g in y_t}
            # Robustness reads the dataset's frames, so it runs while the files are open.
            rob = (robustness_check(wm, ds, emb, val_idx, by_ep, horizons, state_probes, seed, progress)
                   if robustness else None)
        names = [ds.names[int(i)] for i in val_idx]
        train_names = [ds.names[int(i)] for i in train_idx]
    z_v, tok_v, y_v, ep_v = val.frames.arrays()
    feats_v, feats_t = feature_sets(wm, z_v, tok_v), feature_sets(wm, z_t, tok_t)
    probes = {"alpha": ALPHA, "folds": FOLDS, "features": {k: int(v.shape[1]) for k, v in feats_v.items()},
              "z_s_source": _z_s_source(wm),
              "train_to_val": {f: {g: heldout_probe(feats_t[f], y_t[g], feats_v[f], y_v[g]) for g in y_v}
                               for f in feats_v},
              "cv5_by_episode": {f: {g: cv_probe(np.concatenate([feats_t[f], feats_v[f]]),
                                                 np.concatenate([y_t[g], y_v[g]]),
                                                 np.concatenate([ep_t, ep_v]), FOLDS, seed) for g in y_v}
                                 for f in feats_v}}
    # The paper's assumption checks, on the pooled held-out embedding and latent.
    a1, ratios = sensitivity(tok_v, z_v, ep_v, gap=wm.frameskip, seed=seed)
    a2, distances = geometry(tok_v, z_v, seed=seed)
    metrics: dict[str, Any] = {
        "checkpoint": str(checkpoint), "dataset": str(dataset), "cache": str(cache_path), "out_dir": str(out),
        "task": wm.task, "method": wm.method, "seed": seed, "num_hist": wm.cfg.num_hist, "frameskip": wm.frameskip,
        "horizons": horizons, "latent_dim": wm.latent_dim, "task_dims": wm.task_dims.tolist(),
        "episodes": {"val": names, "probe_train": train_names,
                     "val_frames": int(len(z_v)), "probe_train_frames": int(len(z_t))},
        "windows": {"count": len(windows), "max_windows": max_windows,
                    "evaluated": [[names[j], int(t), int(r)] for j, t, r in windows]},
        "rollout": rollout_table(val, state_probes),
        "probes": probes,
        "checks": {"a1_sensitivity": a1, "a2_geometry": a2,
                   "a4_partial_alignment": partial_alignment(probes["cv5_by_episode"])},
        "latent": latent_utilisation(z_v),
        "reconstruction": {"embedding_nmse": val.embedding_nmse, "latent_variance": val.latent_var,
                           "token_variance": val.token_var,
                           "image_ssim": nanmean(val.results().get("ssim_ceiling")),
                           "image_psnr": nanmean(val.results().get("psnr_ceiling"))},
    }
    if "proprio" in y_v:
        metrics["proprio_dims"] = proprio_dim_table(
            _proprio_names(wm.task, y_v["proprio"]), y_v["proprio"], probes["train_to_val"]["z"]["proprio"]["r2_per_dim"],
            {h: metrics["rollout"]["state_r2_per_dim"]["proprio"][h - 1] for h in (1, 5) if h <= horizons})
    if rob is not None:
        metrics["robustness"] = {k: v for k, v in rob.items() if k != "examples"}
    metrics["summary"] = _summary(metrics)
    fig = FigureInputs(val, strip, z_v, wm.task_dims, checkpoint.parent / "log.csv", ratios, distances, rob)
    metrics["files"] = write_outputs(out, metrics, fig if figures else None)
    log.info("eval %s: %s", checkpoint, metrics["summary"])
    return plain(metrics)


def _z_s_block(wm: TCWMWorldModel) -> np.ndarray:
    """The z^s dims A4 probes: the selected ``task_dims``; for TC-WM trained without L_align, the first ``d_s``.

    The ablation has no selection, so the paper's comparison (z^s with vs without L_align) needs a
    block of the same size; the first ``d_s`` dims are the official code's fixed split.
    """
    if wm.method != "tcwm":
        return np.zeros(0, np.int64)
    if len(wm.task_dims):
        return wm.task_dims
    return np.arange(min(int(wm.cfg.d_s), wm.latent_dim), dtype=np.int64)


def _z_s_source(wm: TCWMWorldModel) -> str:
    if wm.method != "tcwm":
        return "none"
    return "task_dims" if len(wm.task_dims) else "first_d_s"


def feature_sets(wm: TCWMWorldModel, z: np.ndarray, tokens: np.ndarray) -> dict[str, np.ndarray]:
    """Probe inputs: pooled latent, its z^s / z^c blocks (TC-WM, the A4 check), pooled frozen tokens (baseline)."""
    out = {"z": z}
    dims = _z_s_block(wm)
    if len(dims):
        rest = np.setdiff1d(np.arange(z.shape[1]), dims)
        out["z_s"] = z[:, dims]
        if len(rest):
            out["z_c"] = z[:, rest]
    out["tokens"] = tokens
    return out


def _proprio_names(task: str, proprio: np.ndarray) -> tuple[str, ...]:
    """The task's proprio labels, or ``p0 ..`` when the dataset's proprio has another width."""
    dims = int(np.asarray(proprio).reshape(len(proprio), -1).shape[1])
    labels = task_spec(task).proprio_labels()
    return labels if len(labels) == dims else tuple(f"p{i}" for i in range(dims))


def _at(values: list[float], h: int) -> float:
    """Value at horizon ``h`` (1-based), NaN when the evaluation stopped short of it."""
    return values[h - 1] if len(values) >= h else float("nan")


def _summary(m: dict[str, Any]) -> dict[str, Any]:
    r, p, c = m["rollout"], m["probes"]["train_to_val"]["z"], m["checks"]
    a1, a2 = c["a1_sensitivity"], c["a2_geometry"]
    out = {"latent_nmse_h1": r["latent_nmse"][0], "latent_nmse_h5": _at(r["latent_nmse"], 5),
           "latent_nmse_hK": r["latent_nmse"][-1],
           "state_r2_proprio_h1": r["state_r2"]["proprio"][0],
           "state_r2_proprio_h5": _at(r["state_r2"]["proprio"], 5),
           "state_r2_proprio_hK": r["state_r2"]["proprio"][-1],
           "a1_sensitivity": {k: a1[k] for k in ("median", "p5", "p95", "zero_dz_fraction")},
           "a2_geometry": {k: a2[k] for k in ("spearman", "pearson")},
           "a4_partial_alignment": c["a4_partial_alignment"],
           "probe_r2": {g: v["r2"] for g, v in p.items()}, "effective_rank": m["latent"]["effective_rank"],
           "collapsed_fraction": m["latent"]["collapsed_fraction"],
           "embedding_nmse": m["reconstruction"]["embedding_nmse"], "ssim_h1": r["ssim"][0], "ssim_hK": r["ssim"][-1],
           "ssim_ceiling": m["reconstruction"]["image_ssim"]}
    if "proprio_dims" in m:
        t = m["proprio_dims"]
        out.update({"state_r2_proprio_median_h1": t.get("median_h1", float("nan")),
                    "state_r2_proprio_median_h5": t.get("median_h5", float("nan")),
                    "proprio_worst_dims_h1": t["worst_h1"]})
    if "robustness" in m:
        out["robustness_relative_change"] = m["robustness"]["relative_change"]
    return out
