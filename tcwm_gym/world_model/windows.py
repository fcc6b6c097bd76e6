"""Training windows from a dataset and its token cache.

A window is ``num_hist + 1`` frames spaced ``frameskip`` env steps apart; the action
attached to frame ``j`` is the concatenation of the ``frameskip`` env actions taken between
frame ``j`` and frame ``j + 1`` (DINO-WM's convention), so the model predicts frame
``j + 1`` from frames ``<= j`` and their actions.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np
import torch

from tcwm_gym.data.dataset import OfflineDataset
from tcwm_gym.data.embed import EmbeddingCache

__all__ = ["Normalizer", "EpisodeTensors", "load_episodes", "WindowSampler", "group_actions"]


@dataclass
class Normalizer:
    """Per-dimension standardisation ``(x - mean) / std``, fitted on training data only."""

    mean: np.ndarray
    std: np.ndarray

    @classmethod
    def fit(cls, x: np.ndarray, eps: float = 1e-6) -> "Normalizer":
        x = np.asarray(x, dtype=np.float64)
        return cls(x.mean(0).astype(np.float32), np.maximum(x.std(0), eps).astype(np.float32))

    def __call__(self, x: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
        if isinstance(x, torch.Tensor):
            return (x - torch.as_tensor(self.mean, device=x.device)) / torch.as_tensor(self.std, device=x.device)
        return (np.asarray(x, dtype=np.float32) - self.mean) / self.std

    def inverse(self, x: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
        if isinstance(x, torch.Tensor):
            return x * torch.as_tensor(self.std, device=x.device) + torch.as_tensor(self.mean, device=x.device)
        return np.asarray(x, dtype=np.float32) * self.std + self.mean

    def to_dict(self) -> dict[str, list[float]]:
        return {"mean": self.mean.tolist(), "std": self.std.tolist()}

    @classmethod
    def from_dict(cls, d: dict[str, list[float]]) -> "Normalizer":
        return cls(np.asarray(d["mean"], np.float32), np.asarray(d["std"], np.float32))


@dataclass
class EpisodeTensors:
    """One episode in memory: tokens (T, N, D) float16, proprio (T, P), actions (T, A)."""

    name: str
    tokens: np.ndarray
    proprio: np.ndarray
    actions: np.ndarray
    probes: dict[str, np.ndarray]


def load_episodes(ds: OfflineDataset, cache: EmbeddingCache, idx: np.ndarray) -> list[EpisodeTensors]:
    """Load the episodes at positions ``idx`` with their cached tokens."""
    out = []
    for i in idx:
        ep = ds.episode(int(i), keys=("proprio", "actions"))
        tok = cache.tokens(ds.names[int(i)]).astype(np.float16)
        if tok.shape[0] != ep["actions"].shape[0]:
            raise ValueError(f"token cache and dataset disagree on the length of {ds.names[int(i)]}; re-run `tcwm embed`")
        out.append(EpisodeTensors(ds.names[int(i)], tok, ep["proprio"], ep["actions"], ds.probes(int(i))))
    return out


def group_actions(actions: np.ndarray, start: int, frameskip: int, count: int) -> np.ndarray:
    """Concatenate ``frameskip`` consecutive env actions per model step: ``(count, fs * A)``."""
    a = actions[start : start + frameskip * count]
    return a.reshape(count, frameskip * actions.shape[1])


class WindowSampler:
    """Enumerates every valid window start and yields shuffled, collated batches.

    Args:
        episodes: episodes in memory.
        num_hist: history frames H (windows hold H + 1 frames).
        frameskip: env steps between model frames.
        proprio_norm: standardisation of proprio (fitted on training episodes).
        action_norm: standardisation of env actions.
    """

    def __init__(self, episodes: list[EpisodeTensors], num_hist: int, frameskip: int,
                 proprio_norm: Normalizer, action_norm: Normalizer) -> None:
        self.episodes = episodes
        self.h, self.fs = num_hist, frameskip
        self.pn, self.an = proprio_norm, action_norm
        span = frameskip * (num_hist + 1)  # env steps covered by frames and their actions
        self.index = np.array(
            [(e, t) for e, ep in enumerate(episodes) for t in range(0, len(ep.actions) - span + 1)], dtype=np.int64
        ).reshape(-1, 2)
        if len(self.index) == 0:
            raise ValueError(
                f"no training window fits: episodes need >= {span} steps for num_hist={num_hist}, "
                f"frameskip={frameskip}; collect longer episodes or lower --num-hist/--frameskip"
            )

    def __len__(self) -> int:
        return len(self.index)

    def window(self, e: int, t: int) -> dict[str, np.ndarray]:
        ep = self.episodes[e]
        frames = t + self.fs * np.arange(self.h + 1)
        return {
            "tokens": ep.tokens[frames].astype(np.float32),
            "proprio": self.pn(ep.proprio[frames]),
            "actions": group_actions(self.an(ep.actions), t, self.fs, self.h + 1),
        }

    def collate(self, rows: np.ndarray) -> dict[str, torch.Tensor]:
        items = [self.window(int(e), int(t)) for e, t in rows]
        return {k: torch.from_numpy(np.stack([it[k] for it in items])) for k in items[0]}

    def batches(self, batch_size: int, rng: np.random.Generator, shuffle: bool = True,
                drop_last: bool = True, start: int = 0) -> Iterator[dict[str, torch.Tensor]]:
        """Collated batches of one pass in a seeded order, from batch ``start`` on (earlier ones are not built)."""
        order = rng.permutation(len(self.index)) if shuffle else np.arange(len(self.index))
        stop = len(order) - (len(order) % batch_size if drop_last and len(order) >= batch_size else 0)
        for s in range(start * batch_size, stop, batch_size):
            yield self.collate(self.index[order[s : s + batch_size]])
