"""benchmarks.paper_checks: one kept row per checked model, one table with the paper's numbers apart."""

from __future__ import annotations

import csv
import math

import pytest
from conftest import TINY_MODEL, write_dot_dataset

from benchmarks import common, paper_checks
from tcwm_gym.data.embed import embed_dataset
from tcwm_gym.encoders import load_encoder
from tcwm_gym.world_model.train import TrainConfig, train

ARGS = ["--tasks", "wall", "--seeds", "0", "--horizons", "2", "--max-windows", "8"]


@pytest.fixture(scope="module")
def wm_runs(tmp_path_factory):
    """The world-model benchmark's run layout, with three tiny wall models of seed 0."""
    root = tmp_path_factory.mktemp("paper_checks")
    data = write_dot_dataset(root / "dots.h5", episodes=6, length=24, size=16)
    cache = embed_dataset(data, load_encoder("random", dim=24, grid=2, input_size=16, seed=0), progress=False)
    for variant, over in (("tcwm", {}), ("no_align", {"use_align": False}), ("dinowm", {"method": "dinowm"})):
        cfg = TrainConfig(dataset=str(data), cache=str(cache), out=str(root / "wm" / "wall" / f"{variant}-s0"), steps=3,
                          batch_size=8, val_batches=1, val_fraction=0.34, vis_steps=10)
        train(cfg, {**TINY_MODEL, **over}, progress=False)
    return root / "wm"


@pytest.fixture
def results(tmp_path, monkeypatch):
    monkeypatch.setattr(common, "RESULTS", tmp_path)
    return tmp_path


def test_main_keeps_a_row_per_model_and_writes_the_table(wm_runs, results, monkeypatch):
    paper_checks.main(ARGS + ["--wm-runs", str(wm_runs)])
    kept = sorted(p.name for p in (results / "paper_checks_runs").glob("*.json"))
    assert kept == [f"wall-{v}-s0-n3.json" for v in ("dinowm", "no_align", "tcwm")]
    rows = {r["variant"]: r for r in common.kept_rows("paper_checks")}
    assert rows["tcwm"]["a4_zs_source"] == "task_dims" and rows["no_align"]["a4_zs_source"] == "first_d_s"
    assert math.isnan(rows["dinowm"]["a4_zs_r2"]) and math.isfinite(rows["dinowm"]["rob_noise_ssim"])
    for r in rows.values():
        assert all(math.isfinite(r[k]) for k in ("a1_median", "a2_spearman", "rob_noise_latent_nmse"))
        assert r["steps"] == 3 and r["seed"] == 0 and "machine" in r
        assert "encoder=random/conv-pool2x2 16px" in r["settings"]
    assert (wm_runs / "wall" / "tcwm-s0" / "eval-checks" / "robustness.csv").exists()
    table = list(csv.DictReader((results / "paper_checks.csv").open()))
    assert len(table) == len(paper_checks.METRICS)
    assert list(table[0]) == ["task", "metric", "tcwm", "no_align", "dinowm", paper_checks.PAPER_COLUMN]
    assert all(line[paper_checks.PAPER_COLUMN] == "" for line in table)  # the paper reports Lift only
    assert table[0]["tcwm"].endswith("(n=1)")
    md = (results / "paper_checks.md").read_text()
    assert "another setup" in md and "encoder random/conv-pool2x2 16px, optimiser steps 3" in md
    table_lines = [ln for ln in md.splitlines() if ln.startswith("|")]
    assert {ln.count("|") for ln in table_lines} == {7}  # no cell breaks the Markdown columns
    # A second run reuses the kept rows: nothing is evaluated again.
    monkeypatch.setattr("tcwm_gym.evaluation.evaluate.evaluate", lambda *a, **k: pytest.fail("re-evaluated"))
    paper_checks.main(ARGS + ["--wm-runs", str(wm_runs)])


def test_paper_numbers_sit_in_their_own_column_on_lift_lines():
    rows = [{"task": "lift", "variant": v, "seed": s, "a1_median": 10.0 + s, "a4_zs_r2": 0.5}
            for v in ("tcwm", "no_align") for s in (0, 1)]
    lines = {line["metric"]: line for line in paper_checks.table(rows)}
    a1 = lines["A1 ‖Δx‖/‖Δz‖, median"]
    assert a1["tcwm"] == "10.500 ± 0.707 (n=2)" and a1[paper_checks.PAPER_COLUMN] == "TC-WM 14.37"
    assert "dinowm" not in a1  # no DINO-WM rows: no column
    assert "0.534" in lines["A4 R² z^s -> s^p"][paper_checks.PAPER_COLUMN]
    assert lines["A2 Spearman of pairwise distances"]["tcwm"] == "nan"
    assert set(paper_checks.PAPER) <= {key for key, _, _ in paper_checks.METRICS}


def test_a_missing_model_says_how_to_train_it(tmp_path):
    with pytest.raises(FileNotFoundError, match="benchmarks.world_model --tasks lift --variants dinowm --seeds 1"):
        paper_checks.checkpoint_of(tmp_path, "lift", "dinowm", 1)
