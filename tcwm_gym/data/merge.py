"""Merge collected datasets of one task into one file (``tcwm merge``).

Why: a collection is defined by its seed, so "100 more demos" is a second collection with
another seed; planners such as LDP then want them as one dataset. Episodes are copied
unchanged (h5py group copies keep the compression), renumbered ``demo_0 .. demo_{n-1}`` in
input order, and the merged file records where each block came from. Episodes whose
seeds repeat (the same collection merged twice) are refused rather than double-counted.

The write is atomic: ``<out>.partial`` is renamed to ``<out>`` once every episode is in.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import h5py

from tcwm_gym.data.dataset import OfflineDataset
from tcwm_gym.data.format import FORMAT, partial_path
from tcwm_gym.errors import DatasetError

__all__ = ["merge_datasets"]

# Facts that must agree for episodes of two files to belong in one dataset.
_SAME = ("task", "image_size", "camera", "action_dim", "proprio_dim", "task_options")


def _check_compatible(first: OfflineDataset, other: OfflineDataset) -> None:
    for key in _SAME:
        a, b = first.meta.get(key), other.meta.get(key)
        if a != b:
            raise DatasetError(f"cannot merge {other.path} into {first.path}: {key} differs ({b!r} vs {a!r}); "
                               "merge only collections of the same task and settings")
    if (first.image_shape, first.state_dim) != (other.image_shape, other.state_dim):
        raise DatasetError(f"cannot merge {other.path} into {first.path}: frame or state shapes differ "
                           f"({other.image_shape}, {other.state_dim} vs {first.image_shape}, {first.state_dim})")


def merge_datasets(inputs: Sequence[str | Path], out: str | Path) -> Path:
    """Write the episodes of ``inputs`` (same task and settings) to one dataset at ``out``.

    Args:
        inputs: two or more dataset paths, merged in this order.
        out: the merged dataset's path (must not be one of the inputs).

    Returns:
        ``out``.

    Raises:
        DatasetError: fewer than two inputs, ``out`` among them, incompatible datasets,
            or repeated episode seeds.
    """
    paths = [Path(p) for p in inputs]
    out = Path(out)
    if len(paths) < 2:
        raise DatasetError("merge needs at least two datasets")
    if any(p.resolve() == out.resolve() for p in paths):
        raise DatasetError(f"the merged dataset {out} must not be one of its inputs; pass another --out")
    sets = [OfflineDataset(p) for p in paths]
    try:
        for ds in sets[1:]:
            _check_compatible(sets[0], ds)
        seen: dict[int, Path] = {}
        for ds in sets:
            for i in range(len(ds)):
                seed = int(ds.episode_attrs(i)["seed"])
                if seed in seen:
                    raise DatasetError(f"episode seed {seed} is in both {seen[seed]} and {ds.path}: these collections "
                                       "overlap (same --seed?); collect the extra episodes with another --seed")
                seen[seed] = ds.path
        tmp = partial_path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        sources: list[dict[str, Any]] = []
        k = 0
        with h5py.File(tmp, "w") as f:
            data = f.create_group("data")
            for ds in sets:
                for i in range(len(ds)):
                    data.copy(ds.group(i), data, name=f"demo_{k}")
                    k += 1
                sources.append({"path": str(ds.path), "seed": ds.meta.get("seed"), "episodes": len(ds),
                                "policy": ds.meta.get("policy")})
            meta = dict(sets[0].meta, merged_from=sources)
            policies = list(dict.fromkeys(str(src["policy"]) for src in sources))
            if len(policies) > 1:  # e.g. scripted demos and perturbed ones: say both, not the first
                meta["policy"] = "+".join(policies)
            data.attrs["format"] = FORMAT
            data.attrs["meta"] = json.dumps(meta, sort_keys=True)
            data.attrs["episodes"] = k
            data.attrs["frames"] = int(sum(ds.num_frames for ds in sets))
            data.attrs["complete"] = True
        os.replace(tmp, out)
    finally:
        for ds in sets:
            ds.close()
    return out
