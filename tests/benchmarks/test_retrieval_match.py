"""benchmarks.retrieval_match on a tiny wall TC-WM + LDP: the chosen demos against the best and chance."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import build_ldp_with_heldout

from agents.ldp import LDPConfig
from benchmarks import common, retrieval_match

CFG = LDPConfig(horizon=3, execute=2, diffusion_steps=4, planner_hidden=16, planner_depth=1, idm_hidden=16,
                idm_depth=1, steps=20, batch_size=16)


def test_rows_bound_each_lookup_between_the_best_demo_and_chance(tmp_path, monkeypatch):
    monkeypatch.setattr(common, "RESULTS", tmp_path / "results")
    ckpt, path, ldp_dir, other = build_ldp_with_heldout(tmp_path, CFG)
    rows = {r["mode"]: r for r in retrieval_match.run(ldp_dir, ckpt, path, other, ["demo", "actions"], episodes=3)}
    assert set(rows) == {"best", "random", "demo", "actions", "position_fit"}
    assert all(r["episodes"] == 3 and r["demos"] == 5 for r in rows.values())
    for mode in ("demo", "actions"):
        assert rows["best"]["object_m_mean"] <= rows[mode]["object_m_mean"] + 1e-12
        assert 0.0 <= rows[mode]["same_as_best"] <= 1.0
    assert "ridge_lam" in rows["actions"] and "ridge_lam" not in rows["demo"]
    assert np.isfinite(rows["position_fit"]["probe_r2"]) and rows["position_fit"]["object_m_mean"] >= 0
    retrieval_match.write_tables()
    md = (tmp_path / "results" / "retrieval_match.md").read_text()
    assert md.count("| wall |") == 5
    # Held-out starts must be new demos.
    with pytest.raises(ValueError, match="shares 5 episode seeds"):
        retrieval_match.run(ldp_dir, ckpt, path, path, ["demo"], episodes=1)
    with pytest.raises(SystemExit, match="does not exist"):
        retrieval_match.main(["--planner", str(tmp_path / "none"), "--checkpoint", str(ckpt), "--index-data",
                              str(path), "--data", str(other)])
