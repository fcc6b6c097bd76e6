"""benchmarks.world_model: which grid cells are left to run (so finished tasks need no dataset)."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from benchmarks import common, world_model


@pytest.fixture
def results(tmp_path, monkeypatch):
    monkeypatch.setattr(common, "RESULTS", tmp_path)
    return tmp_path


def test_pending_lists_only_cells_without_a_kept_row(results):
    common.keep_row("world_model", world_model.row_key("wall", "tcwm", 0, 3000), {"task": "wall"})
    left = world_model.pending("wall", ["tcwm", "dinowm"], [0, 1], 3000)
    assert left == [("dinowm", 0), ("tcwm", 1), ("dinowm", 1)]
    # A row kept at another budget does not count for this one.
    assert ("tcwm", 0) in world_model.pending("wall", ["tcwm"], [0], 500)


def test_a_task_with_every_row_kept_has_nothing_pending(results):
    for seed in (0, 1):
        common.keep_row("world_model", world_model.row_key("reacher", "tcwm", seed, 3000), {"task": "reacher"})
    assert world_model.pending("reacher", ["tcwm"], [0, 1], 3000) == []


def test_the_grid_keeps_reachers_expert_data_apart_from_the_shipped_recipes(tmp_path, monkeypatch):
    import tcwm_gym.defaults

    calls = []
    monkeypatch.setattr(tcwm_gym.defaults, "prepare_default_data",
                        lambda task, work_dir, seed=0, **over: calls.append((task, work_dir, over)) or (None, None))
    world_model.prepare("reacher", tmp_path)
    world_model.prepare("wall", tmp_path)
    assert calls == [("reacher", tmp_path / "expert", {"policy": "expert"}), ("wall", tmp_path, {})]
    # the shipped recipe itself changed: `tcwm build-default reacher` collects random actions
    assert tcwm_gym.defaults.RECIPES["reacher"].policy == "random" != world_model.GRID_POLICY["reacher"]


def test_a_row_another_process_is_training_is_skipped_not_trained_twice(results, tmp_path, monkeypatch):
    from tcwm_gym.atomic import exclusive_lock

    trained = []
    monkeypatch.setattr(world_model, "_train_and_evaluate", lambda *a: trained.append(a) or {"task": "wall"})
    args = argparse.Namespace(steps=3000)
    with exclusive_lock(tmp_path / "runs" / "wall" / "tcwm-s0"):
        assert world_model.run_one("wall", "tcwm", 0, None, None, tmp_path / "runs", args) is None
    assert trained == []
    assert world_model.run_one("wall", "tcwm", 0, None, None, tmp_path / "runs", args) == {"task": "wall"}
    assert len(trained) == 1


def test_one_grid_cell_trains_evaluates_and_keeps_its_row(results, tmp_path):
    """A real (tiny) cell end to end: the kept row and the run's bench.json agree, and a second call reuses it."""
    import json

    from tcwm_gym.data.embed import embed_dataset
    from tcwm_gym.encoders import load_encoder

    from conftest import write_dot_dataset

    data = write_dot_dataset(tmp_path / "dots.h5", episodes=6, length=80, size=16)
    cache = embed_dataset(data, load_encoder("random", dim=24, grid=2, input_size=16, seed=0), progress=False)
    args = argparse.Namespace(steps=4, vis_steps=0, quiet_wait=0.0, quiet_load=99.0)
    row = world_model.run_one("wall", "tcwm", 0, data, cache, tmp_path / "runs", args)
    assert row["steps"] == 4 and row["task"] == "wall" and row["variant"] == "tcwm"
    assert 0 < row["zs_dims"] <= 16 and np.isfinite(row["nmse_h1"])
    assert json.loads((tmp_path / "runs" / "wall" / "tcwm-s0" / "bench.json").read_text()) == row
    assert common.kept_row("world_model", world_model.row_key("wall", "tcwm", 0, 4)) == row
    assert world_model.run_one("wall", "tcwm", 0, None, None, tmp_path / "runs", args) == row
