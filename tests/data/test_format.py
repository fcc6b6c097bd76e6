"""DatasetWriter / OfflineDataset: round trip, resume, atomicity, error paths."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from conftest import make_episode
from tcwm_gym.data import DatasetWriter, OfflineDataset
from tcwm_gym.data.format import partial_path
from tcwm_gym.errors import DatasetError

META = {"task": "wall", "policy": "random", "seed": 0, "image_size": 8, "max_steps": 6, "policy_kwargs": {}}


def test_round_trip_is_lossless(tmp_path):
    path = tmp_path / "d.h5"
    w = DatasetWriter(path, META)
    eps = [make_episode(i) for i in range(3)]
    for ep in eps:
        w.add(ep)
    assert not path.exists() and partial_path(path).exists()  # nothing final before finalize
    w.finalize()
    assert path.exists() and not partial_path(path).exists()
    with OfflineDataset(path) as ds:
        assert len(ds) == 3 and ds.num_frames == 18
        assert ds.image_shape == (8, 8, 3) and ds.action_dim == 2 and ds.proprio_dim == 4 and ds.state_dim == 5
        for i, ep in enumerate(eps):
            got = ds.episode(i)
            np.testing.assert_array_equal(got["rgb"], ep.frames)
            np.testing.assert_array_equal(got["actions"], ep.actions)
            np.testing.assert_array_equal(got["states"], ep.states)
            np.testing.assert_allclose(ds.probes(i)["object"], ep.probes["object"], rtol=1e-6)
            assert ds.episode_attrs(i)["success"] == ep.success
        s = ds.summary()
        assert s["task"] == "wall" and s["episodes"] == 3 and s["success_rate"] == pytest.approx(1 / 3)


def test_rejected_and_dropped_attempts_are_removed(tmp_path):
    path = tmp_path / "d.h5"
    w = DatasetWriter(path, META)
    w.add(make_episode(0))
    w.add(make_episode(1, accepted=False))
    w.add(make_episode(2))
    w.add(make_episode(3))
    assert w.accepted_indices() == [0, 2, 3] and w.done_indices() == {0, 1, 2, 3}
    w.finalize(drop={3})
    with OfflineDataset(path) as ds:
        assert ds.names == ["demo_0", "demo_2"]


def test_resume_keeps_finished_and_drops_half_written(tmp_path):
    path = tmp_path / "d.h5"
    w = DatasetWriter(path, META)
    w.add(make_episode(0))
    w.add(make_episode(1))
    # Simulate a crash in the middle of writing attempt 2: a group without the complete flag.
    w._file["data"].create_group("demo_2")
    w.close()
    w2 = DatasetWriter(path, META, resume=True)
    assert w2.done_indices() == {0, 1}
    w2.add(make_episode(2))
    w2.finalize()
    with OfflineDataset(path) as ds:
        assert len(ds) == 3
        np.testing.assert_array_equal(ds.episode(2)["rgb"], make_episode(2).frames)


def test_resume_with_other_settings_is_refused(tmp_path):
    path = tmp_path / "d.h5"
    DatasetWriter(path, META).close()
    with pytest.raises(DatasetError, match="different settings.*seed"):
        DatasetWriter(path, dict(META, seed=1))


def test_truncated_file_gives_one_line_error(tmp_path):
    path = tmp_path / "d.h5"
    w = DatasetWriter(path, META)
    w.add(make_episode(0))
    w.finalize()
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 3])
    with pytest.raises(DatasetError, match="truncated or not an HDF5") as err:
        OfflineDataset(path)
    assert "\n" not in str(err.value)


def test_foreign_incomplete_and_missing_files(tmp_path):
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f.create_dataset("x", data=np.zeros(3))
    with pytest.raises(DatasetError, match="not a tcwm-gym dataset"):
        OfflineDataset(foreign)
    with pytest.raises(DatasetError, match="does not exist"):
        OfflineDataset(tmp_path / "nope.h5")
    # A partial file next to a missing final file points at resuming.
    DatasetWriter(tmp_path / "half.h5", META).close()
    with pytest.raises(DatasetError, match="resume"):
        OfflineDataset(tmp_path / "half.h5")


def test_short_array_is_reported_as_corrupt(tmp_path):
    path = tmp_path / "d.h5"
    w = DatasetWriter(path, META)
    w.add(make_episode(0))
    w.finalize()
    with h5py.File(path, "a") as f:
        del f["data/demo_0/actions"]
        f["data/demo_0"].create_dataset("actions", data=np.zeros((2, 2), np.float32))
    with pytest.raises(DatasetError, match="short 'actions'"):
        OfflineDataset(path)
