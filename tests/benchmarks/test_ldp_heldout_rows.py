"""benchmarks.ldp_heldout: one kept row per (planner, dataset), the held-out check, the table."""

from __future__ import annotations

import pytest
from conftest import build_ldp_with_heldout

from agents.ldp import LDPConfig
from benchmarks import common, ldp_heldout

CFG = LDPConfig(horizon=3, execute=2, diffusion_steps=4, planner_hidden=16, planner_depth=1, idm_hidden=16,
                idm_depth=1, steps=5, batch_size=16)


@pytest.fixture
def setup(tmp_path, monkeypatch):
    monkeypatch.setattr(common, "RESULTS", tmp_path / "results")
    ckpt, ds, _, other = build_ldp_with_heldout(tmp_path, CFG)
    return tmp_path, ckpt, ds, other


def test_rows_for_each_dataset_are_kept_and_tabled(setup):
    root, ckpt, ds, other = setup
    rows = ldp_heldout.score(root / "ldp", ckpt, {"train": ds, "heldout": other}, draws=1)
    assert [r["role"] for r in rows] == ["train", "heldout"] and [r["episodes"] for r in rows] == [5, 3]
    assert rows[0]["demos"] == 5 and rows[0]["train_steps"] == 5 and rows[0]["condition"] == "plan"
    assert all(r["planner_loss"] > 0 and "draws=1" in r["settings"] for r in rows)
    ldp_heldout.write_tables()
    md = (common.RESULTS / "ldp_heldout.md").read_text()
    assert md.count("| wall | ldp |") == 2 and len(list((common.RESULTS / "ldp_heldout_runs").glob("*.json"))) == 2


def test_data_sharing_episodes_with_training_is_refused(setup):
    root, ckpt, ds, _ = setup
    with pytest.raises(ValueError, match="not held out"):
        ldp_heldout.score(root / "ldp", ckpt, {"train": ds, "heldout": ds}, draws=1)
    with pytest.raises(SystemExit, match="ROLE=PATH"):
        ldp_heldout.main(["--planner", "x", "--checkpoint", "y", "--data", "heldout"])
