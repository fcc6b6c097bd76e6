"""Read a collected dataset: validation, metadata, per-episode arrays, summary."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from tcwm_gym.data.format import FORMAT, open_h5
from tcwm_gym.errors import DatasetError

__all__ = ["OfflineDataset", "episode_split"]


class OfflineDataset:
    """Read-only view of a dataset written by :class:`~tcwm_gym.data.format.DatasetWriter`.

    Opening validates the file once (format tag, completeness, every episode's arrays and
    lengths), so that later reads never fail with a deep h5py traceback.

    Example:
        >>> ds = OfflineDataset("data/wall.h5")            # doctest: +SKIP
        >>> ep = ds.episode(0, keys=("proprio", "actions"))  # doctest: +SKIP

    Raises:
        DatasetError: missing, truncated, foreign or incomplete files.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._file = open_h5(self.path)
        try:
            self._validate()
        except DatasetError:
            self._file.close()
            raise
        except (KeyError, OSError, ValueError) as exc:
            self._file.close()
            raise DatasetError(
                f"dataset {self.path} is corrupt ({exc.__class__.__name__}: {exc}); "
                "delete it and collect it again"
            ) from None

    def _validate(self) -> None:
        f = self._file
        if "data" not in f or f["data"].attrs.get("format") != FORMAT:
            raise DatasetError(f"{self.path} is not a tcwm-gym dataset (expected format {FORMAT})")
        data = f["data"]
        if not bool(data.attrs.get("complete", False)):
            raise DatasetError(f"{self.path} is incomplete; re-run `tcwm collect` to finish it")
        self.meta: dict[str, Any] = json.loads(data.attrs["meta"])
        self.names = sorted(data.keys(), key=lambda n: int(n.split("_")[1]))
        if not self.names:
            raise DatasetError(f"{self.path} holds no episodes; collect with --episodes >= 1")
        self.lengths = np.zeros(len(self.names), dtype=np.int64)
        for i, n in enumerate(self.names):
            g = data[n]
            t = int(g.attrs["length"])
            for key in ("obs/rgb", "obs/proprio", "actions", "states", "rewards"):
                if key not in g or g[key].shape[0] != t:
                    raise DatasetError(f"{self.path}: episode {n} is missing or has a short {key!r}")
            self.lengths[i] = t
        first = data[self.names[0]]
        self.image_shape = tuple(int(x) for x in first["obs/rgb"].shape[1:])
        self.action_dim = int(first["actions"].shape[1])
        self.proprio_dim = int(first["obs/proprio"].shape[1])
        self.state_dim = int(first["states"].shape[1])
        self.probe_dims = {k: int(v.shape[1]) for k, v in first["probe"].items()}

    # -- basic facts ---------------------------------------------------------
    @property
    def task(self) -> str:
        return str(self.meta["task"])

    def __len__(self) -> int:
        return len(self.names)

    @property
    def num_frames(self) -> int:
        return int(self.lengths.sum())

    def group(self, i: int) -> h5py.Group:
        """The HDF5 group of episode ``i`` (0-based position, not attempt index)."""
        return self._file["data"][self.names[i]]

    # -- reading -------------------------------------------------------------
    _KEYS = {
        "rgb": "obs/rgb",
        "proprio": "obs/proprio",
        "actions": "actions",
        "states": "states",
        "rewards": "rewards",
    }

    def episode(self, i: int, keys: tuple[str, ...] = ("rgb", "proprio", "actions", "states", "rewards")) -> dict[str, np.ndarray]:
        """Read whole arrays of episode ``i``; ``probe/<group>`` keys are accepted too."""
        if not 0 <= i < len(self):
            raise IndexError(f"episode {i} out of range 0..{len(self) - 1}")
        g = self.group(i)
        out = {}
        for k in keys:
            path = self._KEYS.get(k, k)
            if path not in g:
                raise KeyError(f"episode has no {k!r}; available: {list(self._KEYS)} + probe/<group>")
            out[k] = g[path][()]
        return out

    def probes(self, i: int) -> dict[str, np.ndarray]:
        """All probe groups of episode ``i``."""
        g = self.group(i)["probe"]
        return {k: g[k][()] for k in g}

    def episode_attrs(self, i: int) -> dict[str, Any]:
        """Seed, return, success and length of episode ``i``."""
        a = self.group(i).attrs
        s = int(a["success"])
        return {
            "seed": int(a["seed"]),
            "return": float(a["return"]),
            "success": None if s < 0 else bool(s),
            "length": int(a["length"]),
        }

    def summary(self) -> dict[str, Any]:
        """The one-line summary printed by ``tcwm info``."""
        attrs = [self.episode_attrs(i) for i in range(len(self))]
        succ = [a["success"] for a in attrs if a["success"] is not None]
        rets = np.array([a["return"] for a in attrs])
        return {
            "task": self.task,
            "episodes": len(self),
            "frames": self.num_frames,
            "image_shape": list(self.image_shape),
            "action_dim": self.action_dim,
            "proprio_dim": self.proprio_dim,
            "state_dim": self.state_dim,
            "probe_groups": self.probe_dims,
            "policy": self.meta.get("policy"),
            "policy_stats": self.meta.get("policy_stats", {}),
            "success_rate": float(np.mean(succ)) if succ else None,
            "return_mean": float(rets.mean()),
            "seed": self.meta.get("seed"),
            "version": self.meta.get("version"),
        }

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> "OfflineDataset":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def episode_split(n_episodes: int, val_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Split episode positions into train / validation sets (by episode, never by frame).

    Returns:
        ``(train_idx, val_idx)``, sorted; validation has at least one episode when
        ``n_episodes >= 2`` and ``val_fraction > 0``.
    """
    if not 0.0 <= val_fraction < 1.0:
        raise ValueError(f"val_fraction must be in [0, 1), got {val_fraction}")
    perm = np.random.default_rng(seed).permutation(n_episodes)
    n_val = int(round(n_episodes * val_fraction))
    if val_fraction > 0 and n_episodes >= 2:
        n_val = max(1, n_val)
    return np.sort(perm[n_val:]), np.sort(perm[:n_val])
