"""The manipulation episode breakdown: outcome classes, and the table built from kept planning rows."""

from __future__ import annotations

import csv

import pytest

from benchmarks import common, episode_breakdown, planning


def _ep(success=False, dist=0.05, moved=0.0, closed=0):
    return {"seed": 0, "success": str(success), "min_eef_object_m": dist, "object_moved_m": moved,
            "object_raised_m": 0.0, "closed_near_steps": closed}


@pytest.mark.parametrize("ep,want", [
    (_ep(success=True, dist=0.005, closed=9), "success"),
    (_ep(dist=0.035, moved=0.044), "pushed"),
    (_ep(dist=0.042, moved=0.0), "missed"),
    (_ep(dist=0.012, moved=0.01, closed=0), "reached_open"),
    (_ep(dist=0.004, moved=0.009, closed=14), "closed_no_lift"),
])
def test_each_episode_gets_one_outcome(ep, want):
    assert episode_breakdown.outcome(ep) == want


def _keep(key_row, episodes):
    key = "lift-strict-ldp-nogoal-tcwm-s0-abc"
    common.keep_row("planning", key, key_row)
    path = planning.episode_rows(key)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(episodes[0]))
        w.writeheader()
        w.writerows(episodes)


ROW = {"task": "lift", "protocol": "strict", "planner": "ldp-nogoal", "method": "tcwm", "wm_seed": 0,
       "settings_id": "abc", "budget": "ldp-h8", "successes": 1, "machine": "m", "seed": 0, "commit": "c",
       "settings": "horizon=8"}


def test_the_table_counts_a_rows_episodes_and_skips_rows_without_the_columns(tmp_path, monkeypatch):
    monkeypatch.setattr(common, "RESULTS", tmp_path)
    assert episode_breakdown.main([]) == []
    _keep(ROW, [_ep(success=True, dist=0.01, closed=3), _ep(dist=0.03, moved=0.05), _ep(dist=0.03, moved=0.06)])
    common.keep_row("planning", "wall-strict-cem-tcwm-s0-abc", {**ROW, "task": "wall", "planner": "cem"})
    (row,) = episode_breakdown.main([])  # the Wall row has no episode table with the columns
    assert (row["episodes"], row["success"], row["pushed"], row["missed"]) == (3, 1, 2, 0)
    assert row["mean_min_eef_object_m"] == pytest.approx((0.01 + 0.03 + 0.03) / 3, abs=1e-4)
    assert row["commit"] == "c" and "pushed" in (tmp_path / "episode_breakdown.md").read_text()


def test_an_episode_table_that_disagrees_with_its_row_is_an_error(tmp_path, monkeypatch):
    monkeypatch.setattr(common, "RESULTS", tmp_path)
    _keep({**ROW, "successes": 2}, [_ep(success=True, dist=0.01, closed=3), _ep()])
    with pytest.raises(ValueError, match="--rerun"):
        episode_breakdown.main([])
