"""``tcwm eval``: held-out evaluation of a trained world model on its validation episodes.

Only the validation episodes recorded in the checkpoint (``header["train"]["val_episodes"]``)
are scored. The training episodes are used for one thing: fitting the linear probes that
read state out of latents (the ``train_to_val`` probes and the rollout state error). The
paper's probe table is reported separately as a by-episode 5-fold CV over *all* episodes
(``cv5_by_episode``), clearly named, because its folds train on validation episodes too.

Written to ``out_dir`` (default ``<checkpoint dir>/eval``): ``metrics.json`` (everything; NaN
is written as ``null``), ``rollout.csv``, ``probes.csv``, ``rollout_strip.png``,
``rollout_error.png``, ``latent_std.png`` and ``training_curves.png`` (when the run's
``log.csv`` is next to the checkpoint).

Example:
    >>> m = evaluate("runs/wall-tcwm-s0/best.safetensors", "data/wall.h5")   # doctest: +SKIP
    >>> m["rollout"]["latent_nmse"][0], m["probes"]["train_to_val"]["z"]["proprio"]["r2"]  # doctest: +SKIP
"""

from __future__ import annotations

import csv
import io
import json
import logging
import math
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm.auto import tqdm

from tcwm_gym.data.dataset import OfflineDataset
from tcwm_gym.data.embed import EmbeddingCache, embedding_path
from tcwm_gym.evaluation import figures as figs
from tcwm_gym.world_model.api import TCWMWorldModel, load_world_model
from tcwm_gym.evaluation.metrics import latent_utilisation
from tcwm_gym.evaluation.rollout import FrameSet, ValidationPass, encode_episode, episode_targets
from tcwm_gym.evaluation.probes import ALPHA, FOLDS, RidgeProbe, cv_probe, heldout_probe, r2_score, rmse
from tcwm_gym.atomic import write_text_atomic

__all__ = ["evaluate", "select_windows", "partial_alignment"]

log = logging.getLogger(__name__)


def evaluate(checkpoint: str | Path, dataset: str | Path, cache: str | Path | None = None,
             out_dir: str | Path | None = None, horizons: int = 10, max_windows: int = 256, seed: int = 0,
             progress: bool = True, probe_frames: int = 20000, device: str = "cpu",
             figures: bool = True) -> dict[str, Any]:
    """Evaluate ``checkpoint`` on the validation episodes of ``dataset``; write metrics and figures.

    Args:
        checkpoint: a ``.safetensors`` checkpoint written by ``tcwm train``.
        dataset: the dataset it was trained on.
        cache: its token cache (default ``<dataset>.<encoder>.emb.h5``); the encoder is not loaded.
        out_dir: output folder (default ``<checkpoint dir>/eval``).
        horizons: open-loop horizons ``1..K`` in model steps (each ``frameskip`` env steps).
        max_windows: validation windows rolled out (a seeded uniform sample of all that fit horizon 1).
        seed: seed of the window sample, the probe-frame sample and the CV folds.
        progress: show progress bars.
        probe_frames: cap on training frames (seeded sample, spread over episodes) used to fit probes.
        device: torch device of the model.
        figures: also draw the PNG figures (the JSON / CSV files are always written).

    Returns:
        The metrics (also in ``metrics.json``); undefined values are NaN here and ``null`` in the file.

    Raises:
        ValueError: dataset / checkpoint / cache that do not belong together, or bad arguments.
    """
    if horizons < 1 or max_windows < 1 or probe_frames < 1:
        raise ValueError(f"horizons={horizons}, max_windows={max_windows}, probe_frames={probe_frames} must be >= 1")
    checkpoint = Path(checkpoint)
    wm = load_world_model(checkpoint, load_encoder=False, device=device)
    header = wm.header
    out = Path(out_dir) if out_dir is not None else checkpoint.parent / "eval"
    cache_path = Path(cache) if cache is not None else embedding_path(dataset, header["encoder"]["name"])
    with OfflineDataset(dataset) as ds, torch.inference_mode():
        train_idx, val_idx = _split_of(header, ds, checkpoint)
        with EmbeddingCache(cache_path, dataset=ds) as emb:
            _check_cache(header, emb)
            rng = np.random.default_rng(seed)
            windows = select_windows(ds.lengths[val_idx], wm.cfg.num_hist, wm.frameskip, horizons, max_windows, rng)
            strip = sorted(range(len(windows)), key=lambda w: -windows[w][2])[:2]
            by_ep: dict[int, list[tuple[int, int, int]]] = {}
            for wid, (j, t, reach) in enumerate(windows):
                by_ep.setdefault(j, []).append((wid, t, reach))
            val = ValidationPass(wm, horizons, by_ep, set(strip))
            val.run(ds, emb, val_idx, progress)
            train = _train_frames(wm, ds, emb, train_idx, probe_frames, rng, progress)
        names = [ds.names[int(i)] for i in val_idx]
        train_names = [ds.names[int(i)] for i in train_idx]
    z_v, tok_v, y_v, ep_v = val.frames.arrays()
    z_t, tok_t, y_t, ep_t = train.arrays()
    feats_v, feats_t = _feature_sets(wm, z_v, tok_v), _feature_sets(wm, z_t, tok_t)
    state_probes = {g: RidgeProbe.fit(z_t, y_t[g]) for g in y_t}
    rollout = _rollout_table(val, horizons, state_probes)
    util = latent_utilisation(z_v)
    metrics: dict[str, Any] = {
        "checkpoint": str(checkpoint), "dataset": str(dataset), "cache": str(cache_path), "out_dir": str(out),
        "task": wm.task, "method": wm.method, "seed": seed, "num_hist": wm.cfg.num_hist, "frameskip": wm.frameskip,
        "horizons": horizons, "latent_dim": wm.latent_dim, "task_dims": wm.task_dims.tolist(),
        "episodes": {"val": names, "probe_train": train_names,
                     "val_frames": int(len(z_v)), "probe_train_frames": int(len(z_t))},
        "windows": {"count": len(windows), "max_windows": max_windows,
                    "evaluated": [[names[j], int(t), int(r)] for j, t, r in windows]},
        "rollout": rollout,
        "probes": {"alpha": ALPHA, "folds": FOLDS, "features": {k: int(v.shape[1]) for k, v in feats_v.items()},
                   "train_to_val": {f: {g: heldout_probe(feats_t[f], y_t[g], feats_v[f], y_v[g]) for g in y_v}
                                    for f in feats_v},
                   "cv5_by_episode": {f: {g: cv_probe(np.concatenate([feats_t[f], feats_v[f]]),
                                                      np.concatenate([y_t[g], y_v[g]]),
                                                      np.concatenate([ep_t, ep_v]), FOLDS, seed) for g in y_v}
                                      for f in feats_v}},
        "latent": util,
        "reconstruction": {"embedding_nmse": val.embedding_nmse, "latent_variance": val.latent_var,
                           "token_variance": val.token_var,
                           "image_ssim": _nanmean(val.results().get("ssim_ceiling")),
                           "image_psnr": _nanmean(val.results().get("psnr_ceiling"))},
    }
    metrics["summary"] = _summary(metrics)
    metrics["files"] = _write_outputs(out, metrics, val, strip if figures else None, z_v, wm, checkpoint)
    log.info("eval %s: %s", checkpoint, metrics["summary"])
    return _plain(metrics)


def select_windows(lengths: np.ndarray, num_hist: int, frameskip: int, horizons: int, max_windows: int,
                   rng: np.random.Generator) -> list[tuple[int, int, int]]:
    """Seeded uniform sample of rollout windows ``(episode position, start, reach)``, sorted.

    Every start whose history and first target frame lie in the episode is a candidate;
    ``reach`` is the longest horizon (``<= horizons``) whose target frame exists.
    """
    cands = [(j, t) for j, n in enumerate(lengths) for t in range(0, int(n) - frameskip * num_hist)]
    if not cands:
        log.warning("no validation episode is long enough for one rollout step (%d env steps)",
                    frameskip * num_hist + 1)
        return []
    pick = np.sort(rng.choice(len(cands), size=min(max_windows, len(cands)), replace=False))
    out = []
    for c in pick:
        j, t = cands[int(c)]
        reach = min(horizons, (int(lengths[j]) - 1 - t) // frameskip - num_hist + 1)
        out.append((j, t, reach))
    return out


def _split_of(header: dict[str, Any], ds: OfflineDataset, ckpt: Path) -> tuple[np.ndarray, np.ndarray]:
    if ds.task != header["task"]:
        raise ValueError(f"{ds.path} holds task {ds.task!r} but {ckpt} was trained on {header['task']!r}; "
                         f"pass the {header['task']!r} dataset it was trained on")
    tr = header.get("train", {})
    if "val_episodes" not in tr or "train_episodes" not in tr:
        raise ValueError(f"{ckpt} records no train/validation split; evaluate a checkpoint written by `tcwm train`")
    for key, want in (tr.get("dataset_meta") or {}).items():
        if want is not None and ds.meta.get(key) is not None and ds.meta.get(key) != want:
            raise ValueError(f"{ds.path} is not the dataset {ckpt} was trained on ({key} {ds.meta.get(key)!r} != "
                             f"{want!r}); pass the training dataset so its validation episodes are held out")
    train_idx = np.asarray(tr["train_episodes"], dtype=np.int64)
    val_idx = np.asarray(tr["val_episodes"], dtype=np.int64)
    if len(val_idx) == 0 or len(train_idx) == 0 or max(train_idx.max(), val_idx.max()) >= len(ds):
        raise ValueError(f"{ckpt}'s episode split does not fit {ds.path} ({len(ds)} episodes); "
                         "pass the dataset it was trained on")
    return train_idx, val_idx


def _check_cache(header: dict[str, Any], emb: EmbeddingCache) -> None:
    want, got = header["encoder"], emb.encoder_info
    keys = ("name", "grid", "dim", "layer")
    if [got.get(k) for k in keys] != [want.get(k) for k in keys] or emb.num_tokens != header["num_tokens"]:
        raise ValueError(f"token cache {emb.path} holds {got.get('name')}/{got.get('layer')} tokens but the "
                         f"checkpoint needs {want.get('name')}/{want.get('layer')}; pass that encoder's cache "
                         "or run `tcwm embed`")


def _train_frames(wm: TCWMWorldModel, ds: OfflineDataset, emb: EmbeddingCache, idx: np.ndarray, cap: int,
                  rng: np.random.Generator, progress: bool) -> FrameSet:
    """Pooled features and targets of (a seeded sample of at most ``cap``) training frames."""
    total = int(ds.lengths[idx].sum())
    out = FrameSet()
    for i in tqdm(idx, desc="eval: probe training frames", disable=not progress):
        n = int(ds.lengths[int(i)])
        take = n if total <= cap else max(1, round(n * cap / total))
        sel = np.sort(rng.choice(n, size=take, replace=False)) if take < n else np.arange(n)
        ep = ds.episode(int(i), keys=("proprio",))
        tokens = emb.tokens(ds.names[int(i)])[sel]
        z = encode_episode(wm, tokens, ep["proprio"][sel])
        targets = {k: v[sel] for k, v in episode_targets(ds, int(i), ep["proprio"]).items()}
        out.add(wm.pooled(z).cpu().numpy(), tokens.mean(axis=1), targets, int(i))
    return out


def _feature_sets(wm: TCWMWorldModel, z: np.ndarray, tokens: np.ndarray) -> dict[str, np.ndarray]:
    """Probe inputs: pooled latent, its z^s / z^c blocks (tcwm, A4 check), pooled frozen tokens (baseline)."""
    out = {"z": z}
    dims = wm.task_dims
    if wm.method == "tcwm" and len(dims):
        rest = np.setdiff1d(np.arange(z.shape[1]), dims)
        out["z_s"] = z[:, dims]
        if len(rest):
            out["z_c"] = z[:, rest]
    out["tokens"] = tokens
    return out


def _rollout_table(val: ValidationPass, k: int, probes: dict[str, RidgeProbe]) -> dict[str, Any]:
    """Per-horizon metrics over the windows that reach each horizon (NaN where none do)."""
    res = val.results()
    nan = [float("nan")] * k
    table: dict[str, Any] = {"horizon": list(range(1, k + 1)), "env_steps": [val.fs * h for h in range(1, k + 1)],
                             "n_windows": [0] * k, "latent_nmse": list(nan), "latent_nmse_copy_last": list(nan),
                             "state_r2": {g: list(nan) for g in probes}, "state_rmse": {g: list(nan) for g in probes},
                             "ssim": list(nan), "psnr": list(nan), "ssim_ceiling": list(nan), "psnr_ceiling": list(nan)}
    if not res:
        return table
    var = val.latent_var
    for h in range(k):
        m = res["mask"][:, h]
        table["n_windows"][h] = int(m.sum())
        if not m.any():
            continue
        table["latent_nmse"][h] = float(res["mse"][m, h].mean() / var)
        table["latent_nmse_copy_last"][h] = float(res["mse_copy"][m, h].mean() / var)
        for g, probe in probes.items():
            pred, true = probe.predict(res["pred_pooled"][m, h]), res["t_" + g][m, h]
            table["state_r2"][g][h] = r2_score(true, pred)
            table["state_rmse"][g][h] = rmse(true, pred)
        for key in ("ssim", "psnr", "ssim_ceiling", "psnr_ceiling"):
            table[key][h] = _nanmean(res[key][m, h])
    return table


def _nanmean(x: np.ndarray | None) -> float:
    if x is None:
        return float("nan")
    x = np.asarray(x, dtype=np.float64)
    return float(x[np.isfinite(x)].mean()) if np.isfinite(x).any() else float("nan")


def _at(values: list[float], h: int) -> float:
    """Value at horizon ``h`` (1-based), NaN when the evaluation stopped short of it."""
    return values[h - 1] if len(values) >= h else float("nan")


def partial_alignment(cv: dict[str, dict[str, dict[str, float]]]) -> dict[str, float]:
    """The paper's A4 check: R² of ``z^s -> s^p`` and of ``z^c -> s^p``, total and per latent dim.

    ``cv`` is the ``cv5_by_episode`` probe table (ridge, alpha 1, 5 folds by episode). A real
    task-centric split puts the proprio information in ``z^s`` with far fewer dims, so its
    per-dim R² is well above ``z^c``'s (paper: 0.0093 vs 0.0035 with d_s = 64 of 256).
    """
    out: dict[str, float] = {}
    for block in ("z_s", "z_c"):
        s = cv.get(block, {}).get("proprio")
        r2, dims = (s["r2"], s["dims"]) if s else (float("nan"), 0)
        out[f"{block}_r2"], out[f"{block}_dims"] = r2, int(dims)
        out[f"{block}_r2_per_dim"] = r2 / dims if dims else float("nan")
    return out


def _summary(m: dict[str, Any]) -> dict[str, Any]:
    r, p = m["rollout"], m["probes"]["train_to_val"]["z"]
    return {"latent_nmse_h1": r["latent_nmse"][0], "latent_nmse_h5": _at(r["latent_nmse"], 5),
            "latent_nmse_hK": r["latent_nmse"][-1],
            "state_r2_proprio_h1": r["state_r2"]["proprio"][0],
            "state_r2_proprio_h5": _at(r["state_r2"]["proprio"], 5),
            "state_r2_proprio_hK": r["state_r2"]["proprio"][-1],
            "a4_partial_alignment": partial_alignment(m["probes"]["cv5_by_episode"]),
            "probe_r2": {g: v["r2"] for g, v in p.items()}, "effective_rank": m["latent"]["effective_rank"],
            "collapsed_fraction": m["latent"]["collapsed_fraction"],
            "embedding_nmse": m["reconstruction"]["embedding_nmse"], "ssim_h1": r["ssim"][0], "ssim_hK": r["ssim"][-1],
            "ssim_ceiling": m["reconstruction"]["image_ssim"]}


# -- outputs ------------------------------------------------------------------------------------
def _atomic_text(path: Path, text: str) -> None:
    write_text_atomic(path, text)


def _csv_text(rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]) if rows else [])
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def _write_outputs(out: Path, m: dict[str, Any], val: ValidationPass, strip: list[int] | None, z_v: np.ndarray,
                   wm: TCWMWorldModel, ckpt: Path) -> dict[str, str]:
    """Write the CSVs, the figures (unless ``strip`` is None) and, last, metrics.json."""
    out.mkdir(parents=True, exist_ok=True)
    r = m["rollout"]
    rows = []
    for h in range(len(r["horizon"])):
        row = {k: r[k][h] for k in ("horizon", "env_steps", "n_windows", "latent_nmse", "latent_nmse_copy_last")}
        for g in r["state_r2"]:
            row[f"r2_{g}"], row[f"rmse_{g}"] = r["state_r2"][g][h], r["state_rmse"][g][h]
        rows.append({**row, **{k: r[k][h] for k in ("ssim", "psnr", "ssim_ceiling", "psnr_ceiling")}})
    files = {"rollout_csv": out / "rollout.csv", "probes_csv": out / "probes.csv"}
    _atomic_text(files["rollout_csv"], _csv_text(rows))
    prow = []
    for proto in ("train_to_val", "cv5_by_episode"):
        for feat, groups in m["probes"][proto].items():
            for g, s in groups.items():
                prow.append({"protocol": proto, "features": feat, "target": g, "r2": s["r2"],
                             "r2_std": s.get("r2_std", float("nan")), "rmse": s["rmse"], "dims": s["dims"]})
    _atomic_text(files["probes_csv"], _csv_text(prow))
    if strip is not None:
        labels = ["t0 (recon)" if val.decode else "t0"] + [f"+{h}" for h in range(1, m["horizons"] + 1)]
        shots = [val.strip[w] for w in strip if w in val.strip]
        files["rollout_strip"] = figs.rollout_strip(out / "rollout_strip.png", [s[0] for s in shots],
                                                    [s[1] for s in shots], labels)
        files["rollout_error"] = figs.rollout_error(out / "rollout_error.png", r)
        files["latent_std"] = figs.latent_std(out / "latent_std.png", z_v.std(axis=0), wm.task_dims)
        curves = figs.training_curves(out / "training_curves.png", ckpt.parent / "log.csv")
        if curves is not None:
            files["training_curves"] = curves
    files["metrics_json"] = out / "metrics.json"
    m["files"] = {k: str(v) for k, v in files.items()}
    _atomic_text(files["metrics_json"], json.dumps(_plain(m, nan_as_none=True), indent=2, allow_nan=False))
    return m["files"]


def _plain(x: Any, nan_as_none: bool = False) -> Any:
    """JSON-friendly copy: numpy scalars/arrays to Python, NaN/inf to None when ``nan_as_none``."""
    if isinstance(x, dict):
        return {str(k): _plain(v, nan_as_none) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [_plain(v, nan_as_none) for v in (x.tolist() if isinstance(x, np.ndarray) else x)]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        return None if nan_as_none and not math.isfinite(v) else v
    return x
