"""The LDP-samples table: paired pooling over the seeds every K was run on, from kept planning rows."""

from __future__ import annotations

import pytest

from benchmarks import common, ldp_samples


def _row(planner, seed, wins, sid="abc", task="lift", t=0.5):
    return {"task": task, "protocol": "strict", "planner": planner, "method": "tcwm", "wm_seed": seed,
            "settings_id": sid, "budget": f"ldp-{sid}", "episodes": 50, "successes": wins,
            "time_per_plan_s": t, "env_steps_mean": 100.0, "load1_start": 1.0, "load1_end": 2.0,
            "machine": "m", "commit": f"c{seed}", "settings": f"horizon=8 seed={seed}"}


def test_lines_pool_only_the_seeds_run_at_every_k():
    rows = [_row("ldp-nogoal", 0, 20), _row("ldp-nogoal", 1, 10), _row("ldp-nogoal", 2, 5),
            _row("ldp-nogoal-k16", 0, 40), _row("ldp-nogoal-k16", 1, 30),
            _row("nn", 0, 45), _row("random", 0, 0)]
    one, many = ldp_samples.sample_rows(rows)
    assert (one["plans_sampled"], one["seeds"], one["successes"], one["episodes"]) == (1, "0 1", 30, 100)
    assert (many["plans_sampled"], many["successes"], many["per_seed"]) == (16, 70, "40 / 50, 30 / 50")
    assert one["success"] == pytest.approx(0.3) and one["ci95_low"] < 0.3 < one["ci95_high"]
    assert many["commit"] == "c0; c1" and many["max_load1"] == 2.0


def test_a_planner_at_one_k_or_another_settings_id_makes_no_line():
    rows = [_row("ldp-nogoal", 0, 20), _row("ldp-nogoal-k16", 0, 40, sid="other"), _row("ldp", 0, 9)]
    assert ldp_samples.sample_rows(rows) == []


def test_the_goal_conditioned_and_unconditioned_planners_are_separate_lines():
    rows = [_row("ldp", 0, 10), _row("ldp-k4", 0, 12), _row("ldp-nogoal", 0, 20), _row("ldp-nogoal-k4", 0, 25)]
    lines = ldp_samples.sample_rows(rows)
    assert [(x["planner"], x["plans_sampled"], x["successes"]) for x in lines] == [
        ("ldp", 1, 10), ("ldp", 4, 12), ("ldp-nogoal", 1, 20), ("ldp-nogoal", 4, 25)]


def test_main_writes_the_table_and_figure_from_kept_rows(tmp_path, monkeypatch):
    monkeypatch.setattr(common, "RESULTS", tmp_path)
    monkeypatch.setattr(ldp_samples, "RESULTS", tmp_path)
    monkeypatch.setattr(ldp_samples, "current", lambda rows: rows)
    assert ldp_samples.main([]) == []
    for i, r in enumerate([_row("ldp-nogoal", 0, 20), _row("ldp-nogoal-k4", 0, 31), _row("ldp-nogoal-k16", 0, 40)]):
        common.keep_row("planning", f"row{i}", r)
    lines = ldp_samples.main([])
    assert [x["plans_sampled"] for x in lines] == [1, 4, 16]
    assert "31 / 50" in (tmp_path / "ldp_samples.md").read_text()
    assert (tmp_path / "ldp_samples.png").stat().st_size > 0
