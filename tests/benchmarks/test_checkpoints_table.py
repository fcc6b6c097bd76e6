"""Checkpoint table: one row per shipped header, targets judged per task family."""

from __future__ import annotations

import math

from benchmarks.checkpoints import TARGETS, row_of
from tcwm_gym.world_model.checkpoint import read_checkpoint, save_checkpoint


def _with_heldout(src, dst, **metrics):
    weights, head = read_checkpoint(src)
    head.pop("format", None)
    head["metrics"] = {"heldout": metrics}
    save_checkpoint(dst, weights, head)
    return dst


def test_row_reads_provenance_and_judges_targets(wall_checkpoint, tmp_path):
    ckpt, _ = wall_checkpoint
    good = _with_heldout(ckpt, tmp_path / "good.safetensors", latent_nmse_h1=0.05, latent_nmse_h5=0.2,
                         state_r2_proprio_h1=0.99, state_r2_proprio_h5=0.9,
                         a4_partial_alignment={"z_s_r2": 0.8, "z_c_r2": 0.5, "z_s_r2_per_dim": 0.2,
                                               "z_c_r2_per_dim": 0.04})
    row = row_of(good)
    assert row["task"] == "wall" and row["meets"] and row["steps"] == row["best_step"] == 4 and row["episodes"] == 5
    assert row["zs_dims"] == len(read_checkpoint(good)[1]["task_dims"]) and row["a4_zs_r2"] == 0.8
    assert row["commit"] and row["date"] and row["size_mb"] > 0
    bad = _with_heldout(ckpt, tmp_path / "bad.safetensors", latent_nmse_h1=0.05, latent_nmse_h5=0.5,
                        state_r2_proprio_h1=0.99, state_r2_proprio_h5=0.9)
    assert not row_of(bad)["meets"]  # h=5 error above the navigation target 0.35


def test_missing_metrics_never_meet_the_targets(wall_checkpoint):
    ckpt, _ = wall_checkpoint
    row = row_of(ckpt)
    assert math.isnan(row["nmse_h1"]) and not row["meets"]
    assert set(TARGETS) == {"navigation", "pushing", "dmc", "manipulation"}


def test_keep_curve_copies_only_validation_rows(tmp_path, monkeypatch):
    import csv

    from benchmarks import checkpoints

    monkeypatch.setattr(checkpoints, "RESULTS", tmp_path / "results")
    log = tmp_path / "log.csv"
    log.write_text("split,passes,step,minutes,lr,nmse_h1,total\n"
                   "train,0.1,10,0.1,0.001,,1.0\nval,0.2,20,0.2,,0.5,0.9\nval,0.4,40,0.4,,0.3,0.7\n")
    out = checkpoints.keep_curve("wall", log)
    rows = list(csv.DictReader(out.open()))
    assert [r["step"] for r in rows] == ["20", "40"] and rows[-1]["nmse_h1"] == "0.3"
    assert "r2_h1" not in rows[0]  # an older log without the column: no empty column made up
    log.write_text("split,passes,step,minutes,lr,nmse_h1,r2_h1,total\n"
                   "train,0.1,10,0.1,0.001,,,1.0\nval,0.2,20,0.2,,0.5,0.7,0.9\n")
    rows = list(csv.DictReader(checkpoints.keep_curve("wall", log).open()))
    assert rows == [{"step": "20", "minutes": "0.2", "nmse_h1": "0.5", "r2_h1": "0.7", "total": "0.9"}]
    assert checkpoints.keep_curve("wall", tmp_path / "missing.csv") is None


def test_seed_rebuilds_sit_beside_their_tasks_shipped_row(wall_checkpoint, tmp_path):
    from benchmarks.checkpoints import seed_rows

    ckpt, _ = wall_checkpoint
    weights, head = read_checkpoint(ckpt)
    head.pop("format", None)
    for seed in (2, 1):
        save_checkpoint(tmp_path / f"wall-s{seed}.safetensors", weights, {**head, "recipe": {"seed": seed}})
    baseline = {**head, "recipe": {"seed": 0}, "model": {**head["model"], "method": "dinowm"}}
    save_checkpoint(tmp_path / "wall-dinowm-s0.safetensors", weights, baseline)  # a planning baseline: no row
    shipped = [{**row_of(ckpt), "seed": 0}, {**row_of(ckpt), "task": "pusht", "seed": 0}]
    rows = seed_rows(shipped, tmp_path)
    assert [(r["task"], r["seed"]) for r in rows] == [("wall", 0), ("wall", 1), ("wall", 2)]  # pusht: no rebuild
    assert seed_rows(shipped, tmp_path / "none") == []


def test_a_changed_recipe_is_named_in_its_row(wall_checkpoint, tmp_path):
    from benchmarks.checkpoints import recipe_overrides

    weights, head = read_checkpoint(wall_checkpoint[0])
    head.pop("format", None)
    assert recipe_overrides(head) == ""  # no recipe recorded: nothing changed
    head["recipe"] = {"command": "tcwm build-default wall --seed 0"}
    assert recipe_overrides(head) == ""
    head["recipe"] = {"command": "tcwm build-default wall --seed 2 --policy random"}
    save_checkpoint(tmp_path / "wall-random-s2.safetensors", weights, head)
    assert row_of(tmp_path / "wall-random-s2.safetensors")["recipe"] == "--policy random"


def test_a_recorded_recipe_is_compared_with_todays_shipped_one(wall_checkpoint):
    from benchmarks.checkpoints import recipe_overrides
    from tcwm_gym.defaults import RECIPES

    _, head = read_checkpoint(wall_checkpoint[0])
    now = RECIPES["reacher"]
    rec = {"episodes": now.episodes, "steps": now.steps, "command": "tcwm build-default reacher --seed 0"}
    # built before Reacher's recipe changed to random actions: no policy recorded, the task's default (expert)
    assert recipe_overrides({**head, "task": "reacher", "recipe": rec}) == "--policy expert"
    assert recipe_overrides({**head, "task": "reacher", "recipe": {**rec, "policy": "random"}}) == ""
    assert recipe_overrides({**head, "task": "reacher", "recipe": {**rec, "policy": "random", "steps": 10}}) == \
        "--steps 10"
    maze = RECIPES["pointmaze"]
    rec = {"episodes": maze.episodes, "steps": maze.steps, "substeps": 5}
    assert recipe_overrides({**head, "task": "pointmaze", "recipe": rec}) == "--substeps 5"  # DINO-WM's maze
    assert recipe_overrides({**head, "task": "pointmaze", "recipe": {**rec, "substeps": 1}}) == ""


def test_the_shipped_file_itself_is_not_listed_twice(wall_checkpoint, tmp_path, monkeypatch):
    import shutil

    from benchmarks.checkpoints import seed_rows

    ckpt, _ = wall_checkpoint
    monkeypatch.setenv("TCWM_CHECKPOINT_DIR", str(tmp_path / "shipped"))
    (tmp_path / "shipped").mkdir()
    shutil.copy(ckpt, tmp_path / "shipped" / "wall.safetensors")
    (tmp_path / "seeds").mkdir()
    shutil.copy(ckpt, tmp_path / "seeds" / "wall-random-s0.safetensors")  # the same bytes: the shipped build
    weights, head = read_checkpoint(ckpt)
    head.pop("format", None)
    save_checkpoint(tmp_path / "seeds" / "wall-s1.safetensors", weights, {**head, "recipe": {"seed": 1}})
    shipped = [{**row_of(ckpt), "seed": 0}]
    assert [(r["task"], r["seed"]) for r in seed_rows(shipped, tmp_path / "seeds")] == [("wall", 0), ("wall", 1)]


def test_plot_curves_draws_the_kept_curves(tmp_path):
    from benchmarks.checkpoints import plot_curves

    curves = tmp_path / "curves"
    curves.mkdir()
    assert plot_curves(curves, tmp_path / "none.png") is None and not (tmp_path / "none.png").exists()
    (curves / "wall_val.csv").write_text("step,minutes,nmse_h1,total\n250,1.0,0.2,0.5\n500,2.0,0.08,0.3\n")
    (curves / "can_val.csv").write_text("step,minutes,nmse_h1,r2_h1,total\n250,1.0,0.3,0.5,0.9\n500,2.0,0.2,0.8,0.7\n")
    out = plot_curves(curves, tmp_path / "curves.png")
    assert out == tmp_path / "curves.png" and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob("*.tmp*"))  # written through a temporary file, nothing left behind


def test_plot_curves_without_r2_columns_draws_no_empty_legend(tmp_path):
    import warnings

    from benchmarks.checkpoints import plot_curves

    curves = tmp_path / "curves"
    curves.mkdir()
    (curves / "wall_val.csv").write_text("step,minutes,nmse_h1,total\n250,1.0,0.2,0.5\n500,2.0,0.08,0.3\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # matplotlib warns on a legend with no labelled artists
        assert plot_curves(curves, tmp_path / "curves.png").stat().st_size > 0
