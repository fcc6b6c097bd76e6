"""merge_datasets / `tcwm merge`: episodes copied intact and renumbered, provenance, refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import make_episode
from tcwm_gym.data import DatasetWriter, OfflineDataset
from tcwm_gym.data.format import partial_path
from tcwm_gym.data.merge import merge_datasets
from tcwm_gym.errors import DatasetError

META = {"task": "wall", "policy": "random", "seed": 0, "image_size": 8, "max_steps": 6, "policy_kwargs": {}}


def _write(path, seed: int, n: int, **meta):
    w = DatasetWriter(path, {**META, "seed": seed, **meta})
    for i in range(n):
        w.add(make_episode(i, seed=100 * seed))
    return w.finalize()


def test_merge_copies_every_episode_in_order(tmp_path):
    a, b = _write(tmp_path / "a.h5", 0, 3), _write(tmp_path / "b.h5", 1, 2)
    out = merge_datasets([a, b], tmp_path / "ab.h5")
    assert not partial_path(out).exists()
    with OfflineDataset(out) as m, OfflineDataset(a) as da, OfflineDataset(b) as db:
        assert len(m) == 5 and m.num_frames == da.num_frames + db.num_frames
        assert m.names == [f"demo_{k}" for k in range(5)]
        pairs = [(da, i) for i in range(3)] + [(db, i) for i in range(2)]
        for k, (src, i) in enumerate(pairs):
            got, want = m.episode(k), src.episode(i)
            for key in want:
                np.testing.assert_array_equal(got[key], want[key])
            assert m.episode_attrs(k) == src.episode_attrs(i)
            np.testing.assert_array_equal(m.probes(k)["object"], src.probes(i)["object"])
        sources = m.meta["merged_from"]
        assert [s["seed"] for s in sources] == [0, 1] and [s["episodes"] for s in sources] == [3, 2]
        assert m.summary()["episodes"] == 5
        assert m.meta["policy"] == "random" and [s["policy"] for s in sources] == ["random", "random"]


def test_merge_of_two_policies_names_both(tmp_path):
    a, b = _write(tmp_path / "a.h5", 0, 2), _write(tmp_path / "b.h5", 1, 2, policy="drift")
    with OfflineDataset(merge_datasets([a, b], tmp_path / "ab.h5")) as m:
        assert m.meta["policy"] == "random+drift"
        assert [s["policy"] for s in m.meta["merged_from"]] == ["random", "drift"]


def test_merge_refuses_overlapping_collections(tmp_path):
    a = _write(tmp_path / "a.h5", 0, 2)
    b = _write(tmp_path / "b.h5", 0, 2)  # same seed: the same episodes again
    with pytest.raises(DatasetError, match="another --seed"):
        merge_datasets([a, b], tmp_path / "ab.h5")
    assert not (tmp_path / "ab.h5").exists()


def test_merge_refuses_other_task_and_bad_arguments(tmp_path):
    a = _write(tmp_path / "a.h5", 0, 2)
    b = _write(tmp_path / "b.h5", 1, 2, task="pointmaze")
    with pytest.raises(DatasetError, match="task differs"):
        merge_datasets([a, b], tmp_path / "ab.h5")
    with pytest.raises(DatasetError, match="at least two"):
        merge_datasets([a], tmp_path / "ab.h5")
    with pytest.raises(DatasetError, match="must not be one of its inputs"):
        merge_datasets([a, b], a)


def test_cli_merge_prints_summary(tmp_path, capsys):
    from tcwm_gym.cli import main

    a, b = _write(tmp_path / "a.h5", 0, 2), _write(tmp_path / "b.h5", 1, 1)
    assert main(["merge", str(a), str(b), "--out", str(tmp_path / "ab.h5")]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line["episodes"] == 3 and line["path"].endswith("ab.h5")
