"""Collection on a real task (Wall): determinism, worker independence, resume, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tcwm_gym.cli import main
from tcwm_gym.data import DatasetWriter, OfflineDataset
from tcwm_gym.data.collect import CollectConfig, collect, episode_seed, run_episode
from tcwm_gym.data.format import partial_path


def _arrays(path):
    with OfflineDataset(path) as ds:
        return [ds.episode(i) for i in range(len(ds))], ds.summary()


def test_collect_wall_records_consistent_episodes(tmp_path):
    out = collect(CollectConfig(task="wall", episodes=3, max_steps=12, out=str(tmp_path / "w.h5"), image_size=32),
                  progress=False)
    eps, summary = _arrays(out)
    assert summary["episodes"] == 3 and summary["frames"] == 36 and summary["proprio_dim"] == 4
    assert summary["image_shape"] == [32, 32, 3] and summary["policy"] == "random"
    for ep in eps:
        assert ep["rgb"].dtype == np.uint8 and ep["actions"].shape == (12, 2)
        assert np.abs(ep["actions"]).max() <= 1.0
        # proprio is the (x, y, vx, vy) of the state at the same step
        np.testing.assert_allclose(ep["proprio"], ep["states"][:, :4], rtol=1e-5, atol=1e-5)


def test_workers_do_not_change_the_dataset(tmp_path):
    a = collect(CollectConfig(task="wall", episodes=3, max_steps=8, out=str(tmp_path / "a.h5"), image_size=16),
                progress=False)
    b = collect(CollectConfig(task="wall", episodes=3, max_steps=8, out=str(tmp_path / "b.h5"), image_size=16,
                              workers=2), progress=False)
    ea, _ = _arrays(a)
    eb, _ = _arrays(b)
    for x, y in zip(ea, eb):
        for k in x:
            np.testing.assert_array_equal(x[k], y[k])
    c = collect(CollectConfig(task="wall", episodes=3, max_steps=8, out=str(tmp_path / "c.h5"), image_size=16,
                              seed=1), progress=False)
    assert not np.array_equal(_arrays(c)[0][0]["states"], ea[0]["states"])


def test_interrupted_collection_resumes_to_the_same_file(tmp_path):
    cfg = CollectConfig(task="wall", episodes=4, max_steps=8, out=str(tmp_path / "r.h5"), image_size=16)
    full, _ = _arrays(collect(CollectConfig(**{**cfg.__dict__, "out": str(tmp_path / "full.h5")}), progress=False))
    # A run killed after two episodes leaves a partial file with those two.
    meta = {"task": "wall", "policy": "random", "policy_kwargs": {}, "seed": 0, "image_size": 16, "max_steps": 8}
    w = DatasetWriter(tmp_path / "r.h5", meta)
    for k in range(2):
        w.add(run_episode("wall", "random", 16, 8, k, episode_seed(0, k)))
    w.close()
    assert partial_path(tmp_path / "r.h5").exists() and not (tmp_path / "r.h5").exists()
    resumed, summary = _arrays(collect(cfg, progress=False))
    assert summary["episodes"] == 4 and summary["policy_stats"]["attempts"] == 4
    for x, y in zip(full, resumed):
        np.testing.assert_array_equal(x["rgb"], y["rgb"])


def test_cli_collect_info_and_errors(tmp_path, capsys):
    out = tmp_path / "cli.h5"
    assert main(["collect", "wall", "--episodes", "2", "--max-steps", "6", "--image-size", "16",
                 "--out", str(out), "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["info", str(out)]) == 0
    info = json.loads(capsys.readouterr().out.strip())
    assert info["task"] == "wall" and info["episodes"] == 2 and info["proprio_dim"] == 4
    out.write_bytes(out.read_bytes()[:500])
    assert main(["info", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("tcwm info: error:") and "truncated" in err and "\n" not in err
    with pytest.raises(SystemExit):
        main(["collect", "nosuchtask"])
    assert main(["collect", "wall", "--policy", "expert", "--episodes", "1", "--out", str(tmp_path / "x.h5")]) == 2
    assert "not available for task 'wall'" in capsys.readouterr().err
    assert main(["tasks", "--json"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.strip().splitlines()]
    assert [r["task"] for r in rows] == ["pointmaze", "wall", "pusht", "reacher", "cheetah", "hopper", "lift", "can", "square"]


def test_dataset_level_filter_drops_low_return_episodes(tmp_path, monkeypatch):
    """A policy's dataset_filter (the DMC return filter) is applied when the file is finalised."""
    from tcwm_gym.policies.base import RandomPolicy

    def keep_first_two(self, returns):
        return np.arange(len(returns)) < 2

    monkeypatch.setattr(RandomPolicy, "dataset_filter", keep_first_two)
    out = collect(CollectConfig(task="wall", episodes=4, max_steps=6, out=str(tmp_path / "f.h5"), image_size=16),
                  progress=False)
    _, summary = _arrays(out)
    assert summary["episodes"] == 2 and summary["policy_stats"]["filtered_out"] == 2



def test_pointmaze_substeps_are_recorded_and_change_the_dynamics(tmp_path):
    def states(substeps, name):
        out = collect(CollectConfig(task="pointmaze", episodes=1, max_steps=12, out=str(tmp_path / name),
                                    image_size=16, substeps=substeps), progress=False)
        with OfflineDataset(out) as ds:
            return ds.meta.get("task_options"), ds.episode(0)["states"]

    (opts1, s1), (opts5, s5) = states(1, "one.h5"), states(5, "five.h5")
    assert opts1 is None and opts5 == {"substeps": 5}  # the default leaves the metadata as it was
    np.testing.assert_allclose(s1[0], s5[0])  # same seed, same start
    path1, path5 = np.abs(np.diff(s1[:, :2], axis=0)).sum(), np.abs(np.diff(s5[:, :2], axis=0)).sum()
    assert path5 > 2.0 * path1  # the same forces, held 5x as long
    with pytest.raises(ValueError, match="PointMaze option"):
        CollectConfig(task="wall", substeps=5)
