"""Planning benchmark tables: per-seed rows summarised per (budget, task, method)."""

from __future__ import annotations

import pytest

from benchmarks import common, planning


def _row(method: str, seed: int, success: float, t: float) -> dict:
    return {"task": "wall", "method": method, "planner": "cem", "wm_seed": seed, "budget": "cem-n10-i2-e2-r1",
            "episodes": 2, "success_rate": success, "final_latent_distance": 1.0 + seed, "time_per_plan_s": t,
            "env_steps_mean": 5.0, "anchor": "x", **common.stamp(seed)}


def test_summary_is_mean_and_std_over_seeds():
    rows = [_row("tcwm", 0, 0.5, 1.0), _row("tcwm", 1, 1.0, 3.0), _row("dinowm", 0, 0.0, 4.0)]
    summ = {r["method"]: r for r in planning.summarise(rows)}
    assert summ["tcwm"]["seeds"] == 2 and summ["tcwm"]["success_rate"] == "0.75 ± 0.35 (n=2)"
    assert summ["tcwm"]["time_per_plan_s"] == "2.00 ± 1.41 (n=2)" and summ["dinowm"]["seeds"] == 1


def test_write_tables_writes_csv_markdown_and_plot(tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    monkeypatch.setattr(common, "RESULTS", tmp_path)
    monkeypatch.setattr(planning, "RESULTS", tmp_path)
    planning.write_tables([_row("tcwm", 0, 0.5, 1.0), _row("dinowm", 0, 0.0, 4.0)])
    assert (tmp_path / "planning.csv").exists() and (tmp_path / "planning.png").stat().st_size > 0
    assert "0.50 ± nan (n=1)" in (tmp_path / "planning_summary.md").read_text()
