"""What ``tcwm eval`` scores: the checkpoint's held-out episodes, their rollout windows, probe frames.

Only the validation episodes recorded in the checkpoint (``header["train"]["val_episodes"]``)
are scored. The training episodes serve one purpose: fitting the linear probes that read state
out of latents (:func:`train_frames`, a seeded sample spread over the episodes). Every check
here refuses a dataset, checkpoint or token cache that do not belong together, with a one-line
error that names what to pass instead.

Example:
    >>> import numpy as np
    >>> select_windows(np.array([24, 24]), num_hist=2, frameskip=2, horizons=3, max_windows=2,
    ...                rng=np.random.default_rng(0))
    [(1, 5, 3), (1, 13, 3)]
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from tcwm_gym.data.dataset import OfflineDataset
from tcwm_gym.data.embed import EmbeddingCache
from tcwm_gym.evaluation.rollout import FrameSet, encode_episode, episode_targets
from tcwm_gym.world_model.api import TCWMWorldModel

__all__ = ["Window", "split_of", "check_cache", "select_windows", "windows_by_episode", "train_frames"]

log = logging.getLogger(__name__)

Window = tuple[int, int, int]
"""``(episode position in the validation list, start env step, reach in model steps)``."""


def split_of(header: dict[str, Any], ds: OfflineDataset, ckpt: Path) -> tuple[np.ndarray, np.ndarray]:
    """``(train episode indices, validation episode indices)`` recorded in the checkpoint.

    Raises:
        ValueError: another task's dataset, a dataset other than the training one, or a
            checkpoint without a recorded split.
    """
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


def check_cache(header: dict[str, Any], emb: EmbeddingCache) -> None:
    """Refuse a token cache made by another encoder (or layer / grid) than the checkpoint's.

    Raises:
        ValueError: the cache's encoder does not match.
    """
    want, got = header["encoder"], emb.encoder_info
    keys = ("name", "grid", "dim", "layer")
    if [got.get(k) for k in keys] != [want.get(k) for k in keys] or emb.num_tokens != header["num_tokens"]:
        raise ValueError(f"token cache {emb.path} holds {got.get('name')}/{got.get('layer')} tokens but the "
                         f"checkpoint needs {want.get('name')}/{want.get('layer')}; pass that encoder's cache "
                         "or run `tcwm embed`")


def select_windows(lengths: np.ndarray, num_hist: int, frameskip: int, horizons: int, max_windows: int,
                   rng: np.random.Generator) -> list[Window]:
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


def windows_by_episode(windows: list[Window]) -> dict[int, list[Window]]:
    """``{episode position: [(window id, start, reach), ...]}``, the form the validation pass streams."""
    by_ep: dict[int, list[Window]] = {}
    for wid, (j, t, reach) in enumerate(windows):
        by_ep.setdefault(j, []).append((wid, t, reach))
    return by_ep


def train_frames(wm: TCWMWorldModel, ds: OfflineDataset, emb: EmbeddingCache, idx: np.ndarray, cap: int,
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
