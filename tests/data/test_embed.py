"""Token caches: what a cache holds, and the one-line errors of a missing, partial, foreign or corrupt one."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from conftest import write_dot_dataset
from tcwm_gym.data import OfflineDataset
from tcwm_gym.data.embed import EmbeddingCache, embed_dataset, embedding_path
from tcwm_gym.encoders import load_encoder
from tcwm_gym.errors import DatasetError


def _enc():
    return load_encoder("random", dim=24, grid=2, input_size=16, seed=0)


def test_cache_holds_one_token_grid_per_frame_and_is_deterministic(tmp_path):
    data = write_dot_dataset(tmp_path / "dots.h5", episodes=2, length=6, size=16)
    cache = embed_dataset(data, _enc(), progress=False)
    assert cache == embedding_path(data, "random") == tmp_path / "dots.random.emb.h5"
    again = embed_dataset(data, _enc(), out=tmp_path / "again.emb.h5", progress=False)
    with OfflineDataset(data) as ds, EmbeddingCache(cache, ds) as ec, EmbeddingCache(again, ds) as ec2:
        assert (ec.num_tokens, ec.dim) == (4, 24)
        for name in ds.names:
            tok = ec.tokens(name)
            assert tok.shape == (6, 4, 24) and tok.dtype == np.float32
            np.testing.assert_array_equal(tok, ec2.tokens(name))
        assert not np.allclose(ec.tokens(ds.names[0]), ec.tokens(ds.names[1]))


def test_missing_cache_names_the_embed_command_with_its_encoder(tmp_path):
    data = write_dot_dataset(tmp_path / "dots.h5", episodes=1, length=4, size=16)
    with OfflineDataset(data) as ds:
        with pytest.raises(DatasetError, match=r"`tcwm embed .*dots\.h5 --encoder efficientnet-lite0`") as err:
            EmbeddingCache(embedding_path(data, "efficientnet-lite0"), ds)
        assert "\n" not in str(err.value)
        with pytest.raises(DatasetError, match=r"--out .*elsewhere\.h5`"):
            EmbeddingCache(tmp_path / "sub" / "elsewhere.h5", ds)
    with pytest.raises(DatasetError, match="does not exist"):
        EmbeddingCache(tmp_path / "none.emb.h5")


def test_cache_of_another_dataset_or_incomplete_or_truncated_is_refused(tmp_path):
    a = write_dot_dataset(tmp_path / "a.h5", episodes=2, length=4, size=16, seed=0)
    b = write_dot_dataset(tmp_path / "b.h5", episodes=3, length=4, size=16, seed=1)
    cache = embed_dataset(a, _enc(), progress=False)
    with OfflineDataset(b) as ds, pytest.raises(DatasetError, match="different dataset"):
        EmbeddingCache(cache, ds)
    incomplete = tmp_path / "incomplete.emb.h5"
    incomplete.write_bytes(cache.read_bytes())
    with h5py.File(incomplete, "a") as f:
        f["emb"].attrs["complete"] = False
    with pytest.raises(DatasetError, match="not a complete embedding cache"):
        EmbeddingCache(incomplete)
    cut = tmp_path / "cut.emb.h5"
    cut.write_bytes(cache.read_bytes()[:300])
    with pytest.raises(DatasetError) as err:
        EmbeddingCache(cut)
    assert "\n" not in str(err.value)
