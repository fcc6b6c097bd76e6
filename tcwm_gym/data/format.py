"""The on-disk dataset format: one HDF5 file, robomimic-like layout.

Layout::

    /data                       attrs: format, task, meta (JSON), complete, totals
    /data/demo_<k>              attrs: accepted, complete, seed, length, return, success
    /data/demo_<k>/obs/rgb      uint8 (T, H, W, 3), gzip, one frame per chunk (lossless)
    /data/demo_<k>/obs/proprio  float32 (T, P)
    /data/demo_<k>/actions      float32 (T, A), normalised to [-1, 1]; action t is taken at obs t
    /data/demo_<k>/states       float64 (T, S), restorable simulator state
    /data/demo_<k>/rewards      float32 (T,)
    /data/demo_<k>/probe/<g>    float32 (T, k_g), ground-truth groups for probes

``k`` is the attempt index; its seed is derived from the dataset seed and ``k`` only, so a
dataset is the same whatever the number of workers. Attempts a policy rejects (failed
scripted demos) are kept as empty groups while collecting, so a resumed run knows they
were tried, and are dropped when the file is finalised.

Writes go to ``<path>.partial`` and the file is renamed to ``<path>`` only when complete.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from tcwm_gym.errors import DatasetError

__all__ = ["FORMAT", "Episode", "DatasetWriter", "partial_path", "open_h5"]

FORMAT = "tcwm-gym-dataset/1"
log = logging.getLogger(__name__)


@dataclass
class Episode:
    """One recorded episode (or a rejected attempt, when ``accepted`` is False)."""

    index: int
    seed: int
    frames: np.ndarray
    proprio: np.ndarray
    actions: np.ndarray
    states: np.ndarray
    rewards: np.ndarray
    probes: dict[str, np.ndarray] = field(default_factory=dict)
    success: bool | None = None
    accepted: bool = True

    @property
    def length(self) -> int:
        return int(len(self.actions))

    @property
    def episode_return(self) -> float:
        return float(np.sum(self.rewards))


def partial_path(path: Path) -> Path:
    """Where a file being written lives until it is complete."""
    return path.with_name(path.name + ".partial")


def open_h5(path: Path, what: str = "dataset", make: str | None = None) -> h5py.File:
    """Open an HDF5 file read-only, turning h5py's errors into one line.

    Args:
        path: the file.
        what: what it is, for the message.
        make: the command that writes (and resumes) it, named when it is missing
            (default: a dataset's `tcwm collect`, named only when an unfinished one exists).

    Raises:
        DatasetError: if the file is missing, truncated or not HDF5.
    """
    path = Path(path)
    if not path.exists():
        hint = ""
        if partial_path(path).exists():
            hint = f" (an unfinished one exists: re-run {make or 'the same `tcwm collect`'} to resume it)"
        elif make:
            hint = f"; make it with {make}"
        raise DatasetError(f"{what} {path} does not exist{hint}")
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        raise DatasetError(
            f"{what} {path} is truncated or not an HDF5 file ({exc.__class__.__name__}); "
            "delete it and re-create it"
        ) from None


class DatasetWriter:
    """Append episodes to ``<path>.partial`` and finalise atomically.

    Args:
        path: final dataset path.
        meta: metadata recorded in the file (task, camera, image size, seed, policy, ...).
        resume: continue an existing ``.partial`` file written with the same metadata.

    Raises:
        DatasetError: if the partial file belongs to a different collection.
    """

    # Metadata that must match for a partial file to be resumed.
    _RESUME_KEYS = ("task", "policy", "seed", "image_size", "max_steps", "policy_kwargs", "task_options")

    def __init__(self, path: Path, meta: dict[str, Any], resume: bool = True) -> None:
        self.path = Path(path)
        self.meta = dict(meta)
        self.tmp = partial_path(self.path)
        self.tmp.parent.mkdir(parents=True, exist_ok=True)
        if self.tmp.exists() and resume:
            self._file = self._open_partial()
        else:
            self._file = self._fresh()

    def _open_partial(self) -> h5py.File:
        try:
            f = h5py.File(self.tmp, "a")
        except OSError:
            log.warning("partial file %s is unreadable; starting over", self.tmp)
            self.tmp.unlink()
            return self._fresh()
        old = json.loads(f["data"].attrs.get("meta", "{}"))
        diff = [k for k in self._RESUME_KEYS if old.get(k) != self.meta.get(k)]
        if diff:
            f.close()
            raise DatasetError(
                f"{self.tmp} was started with different settings ({', '.join(diff)}); "
                "delete it or pass the same options to resume"
            )
        # An attempt interrupted mid-write is incomplete: drop it, it is redone.
        for name in list(f["data"].keys()):
            if not f["data"][name].attrs.get("complete", False):
                del f["data"][name]
        log.info("resuming %s with %d attempts done", self.tmp, len(f["data"]))
        return f

    def _fresh(self) -> h5py.File:
        f = h5py.File(self.tmp, "w")
        data = f.create_group("data")
        data.attrs["format"] = FORMAT
        data.attrs["meta"] = json.dumps(self.meta, sort_keys=True)
        data.attrs["complete"] = False
        f.flush()
        return f

    # -- state -------------------------------------------------------------
    def done_indices(self) -> set[int]:
        """Attempt indices already written (accepted or rejected)."""
        return {int(n.split("_")[1]) for n in self._file["data"].keys()}

    def accepted_indices(self) -> list[int]:
        """Attempt indices of accepted episodes, sorted."""
        d = self._file["data"]
        return sorted(int(n.split("_")[1]) for n in d if d[n].attrs.get("accepted", False))

    def returns(self) -> dict[int, float]:
        """Return of each accepted episode, by attempt index."""
        d = self._file["data"]
        return {i: float(d[f"demo_{i}"].attrs["return"]) for i in self.accepted_indices()}

    # -- writing -------------------------------------------------------------
    def add(self, ep: Episode) -> None:
        """Write one finished attempt; it is marked complete only after all arrays."""
        g = self._file["data"].create_group(f"demo_{ep.index}")
        g.attrs["seed"] = ep.seed
        g.attrs["accepted"] = bool(ep.accepted)
        g.attrs["return"] = ep.episode_return
        g.attrs["success"] = -1 if ep.success is None else int(ep.success)
        if ep.accepted:
            t, h, w, c = ep.frames.shape
            obs = g.create_group("obs")
            obs.create_dataset(
                "rgb", data=ep.frames, dtype=np.uint8, chunks=(1, h, w, c), compression="gzip",
                compression_opts=4,
            )
            obs.create_dataset("proprio", data=ep.proprio.astype(np.float32))
            g.create_dataset("actions", data=ep.actions.astype(np.float32))
            g.create_dataset("states", data=ep.states.astype(np.float64))
            g.create_dataset("rewards", data=ep.rewards.astype(np.float32))
            probe = g.create_group("probe")
            for name, arr in ep.probes.items():
                probe.create_dataset(name, data=np.asarray(arr, dtype=np.float32))
        g.attrs["length"] = ep.length if ep.accepted else 0
        g.attrs["complete"] = True
        self._file.flush()

    def finalize(self, drop: set[int] = frozenset(), extra_meta: dict[str, Any] | None = None) -> Path:
        """Drop rejected attempts (and ``drop``), record totals, rename into place."""
        d = self._file["data"]
        for name in list(d.keys()):
            idx = int(name.split("_")[1])
            if not d[name].attrs.get("accepted", False) or idx in drop:
                del d[name]
        meta = dict(self.meta, **(extra_meta or {}))
        d.attrs["meta"] = json.dumps(meta, sort_keys=True)
        d.attrs["episodes"] = len(d)
        d.attrs["frames"] = int(sum(int(d[n].attrs["length"]) for n in d))
        d.attrs["complete"] = True
        self._file.flush()
        self._file.close()
        os.replace(self.tmp, self.path)
        return self.path

    def close(self) -> None:
        """Close without finalising (the partial file stays for a later resume)."""
        if self._file.id.valid:
            self._file.close()
