"""Precompute and cache frozen-encoder patch tokens for a dataset.

Training never re-runs the encoder: ``tcwm embed`` writes one token file per
(dataset, encoder) pair next to the dataset::

    <dataset>.<encoder>.emb.h5
    /emb                   attrs: format, encoder (JSON info), dataset fingerprint, complete
    /emb/demo_<k>/tokens   float16 (T, N, D)

Episodes are the resume unit: an interrupted run keeps the finished episodes in
``<file>.partial`` and continues from there.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from tqdm.auto import tqdm

from tcwm_gym.data.dataset import OfflineDataset
from tcwm_gym.data.format import open_h5, partial_path
from tcwm_gym.errors import DatasetError

__all__ = ["EMB_FORMAT", "embedding_path", "embed_dataset", "EmbeddingCache"]

EMB_FORMAT = "tcwm-gym-embeddings/1"
log = logging.getLogger(__name__)


def embedding_path(dataset: str | Path, encoder: str) -> Path:
    """Default token-cache path for ``dataset`` and encoder id ``encoder``."""
    p = Path(dataset)
    return p.with_name(f"{p.stem}.{encoder}.emb.h5")


def _embed_command(dataset: Path, cache: Path) -> str:
    """The ``tcwm embed`` call that writes ``cache`` for ``dataset`` (its encoder read from a default name)."""
    prefix, suffix = f"{Path(dataset).stem}.", ".emb.h5"
    name = cache.name
    if cache.parent == Path(dataset).parent and name.startswith(prefix) and name.endswith(suffix):
        return f"tcwm embed {dataset} --encoder {name[len(prefix):-len(suffix)]}"
    return f"tcwm embed {dataset} --out {cache}"


def _fingerprint(ds: OfflineDataset) -> dict[str, Any]:
    return {"task": ds.task, "episodes": len(ds), "frames": ds.num_frames, "seed": ds.meta.get("seed"),
            "names": ",".join(ds.names)}


def embed_dataset(
    dataset: str | Path,
    encoder: Any,
    out: str | Path | None = None,
    batch_size: int = 64,
    progress: bool = True,
) -> Path:
    """Encode every frame of ``dataset`` with the frozen ``encoder`` and cache the tokens.

    Args:
        dataset: path of a collected dataset.
        encoder: a loaded :class:`~tcwm_gym.encoders.FrozenEncoder`.
        out: cache path (default :func:`embedding_path`).
        batch_size: frames per encoder call.
        progress: show a progress bar over frames.

    Returns:
        The path of the finished cache.
    """
    with OfflineDataset(dataset) as ds:
        out = Path(out) if out else embedding_path(dataset, encoder.info.name)
        tmp = partial_path(out)
        info = json.dumps(encoder.info.to_dict(), sort_keys=True)
        fp = json.dumps(_fingerprint(ds), sort_keys=True)
        f = None
        if tmp.exists():
            try:
                f = h5py.File(tmp, "a")
                if f["emb"].attrs["encoder"] != info or f["emb"].attrs["dataset"] != fp:
                    log.warning("%s was made with another encoder or dataset; starting over", tmp)
                    f.close()
                    f = None
            except (OSError, KeyError):
                f = None
        if f is None:
            f = h5py.File(tmp, "w")
            g = f.create_group("emb")
            g.attrs.update(format=EMB_FORMAT, encoder=info, dataset=fp, complete=False)
        root = f["emb"]
        for name in list(root.keys()):
            if not root[name].attrs.get("complete", False):
                del root[name]
        todo = [i for i, n in enumerate(ds.names) if n not in root]
        n_todo = int(sum(ds.lengths[i] for i in todo))
        bar = tqdm(total=ds.num_frames, initial=ds.num_frames - n_todo, unit="frame",
                   desc=f"embed {encoder.info.name}", disable=not progress)
        try:
            for i in todo:
                rgb = ds.group(i)["obs/rgb"]
                chunks = []
                for s in range(0, rgb.shape[0], batch_size):
                    frames = rgb[s : s + batch_size]
                    chunks.append(encoder.encode_batched(frames, batch_size=batch_size).astype(np.float16))
                    bar.update(len(frames))
                g = root.create_group(ds.names[i])
                g.create_dataset("tokens", data=np.concatenate(chunks), chunks=True)
                g.attrs["complete"] = True
                f.flush()
            root.attrs["complete"] = True
        finally:
            bar.close()
            f.close()
        os.replace(tmp, out)
    return out


class EmbeddingCache:
    """Read-only access to cached tokens, validated against the dataset it came from.

    Raises:
        DatasetError: missing/truncated cache, or one made from a different dataset.
    """

    def __init__(self, path: str | Path, dataset: OfflineDataset | None = None) -> None:
        self.path = Path(path)
        make = f"`{_embed_command(dataset.path, self.path)}`" if dataset is not None else "`tcwm embed`"
        self._file = open_h5(self.path, what="embedding cache", make=make)
        try:
            root = self._file["emb"]
            if root.attrs.get("format") != EMB_FORMAT or not root.attrs.get("complete", False):
                raise DatasetError(f"{self.path} is not a complete embedding cache; re-run `tcwm embed`")
            self.encoder_info: dict[str, Any] = json.loads(root.attrs["encoder"])
            self.fingerprint: dict[str, Any] = json.loads(root.attrs["dataset"])
        except KeyError:
            self._file.close()
            raise DatasetError(f"{self.path} is corrupt; delete it and re-run `tcwm embed`") from None
        if dataset is not None and self.fingerprint != _fingerprint(dataset):
            self._file.close()
            raise DatasetError(
                f"{self.path} was computed from a different dataset than {dataset.path}; re-run `tcwm embed`"
            )
        first = root[next(iter(root.keys()))]["tokens"]
        self.num_tokens, self.dim = int(first.shape[1]), int(first.shape[2])

    def tokens(self, name: str) -> np.ndarray:
        """Tokens ``(T, N, D)`` as float32 of the episode group ``name`` (e.g. ``demo_3``)."""
        return self._file["emb"][name]["tokens"][()].astype(np.float32)

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> "EmbeddingCache":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
