"""SAC benchmark tables: rows of different budgets are never averaged together."""

from __future__ import annotations

import csv
import json

from benchmarks import common, sac_latent


def _row(obs: str, seed: int, steps: int, ret: float) -> dict:
    curve = [{"step": steps // 2, "return_mean": ret / 2, "return_std": 0.0},
             {"step": steps, "return_mean": ret, "return_std": 0.0}]
    return {"task": "reacher", "obs": obs, "seed": seed, "env_steps": steps, "final_return": ret,
            "curve": json.dumps(curve), "wall_s": 1.0, **common.stamp(seed)}


def test_summary_groups_by_task_budget_and_observation(tmp_path, monkeypatch):
    monkeypatch.setattr(common, "RESULTS", tmp_path)
    monkeypatch.setattr(sac_latent, "RESULTS", tmp_path)
    rows = [_row("latent", 0, 100, 10.0), _row("latent", 1, 100, 30.0), _row("state", 0, 100, 50.0),
            _row("latent", 0, 200, 99.0)]
    sac_latent._write(rows)
    summ = list(csv.DictReader((tmp_path / "sac_latent_summary.csv").open()))
    got = {(r["env_steps"], r["obs"]): (r["seeds"], r["return"], r["curve_mean_return"]) for r in summ}
    assert got == {("100", "latent"): ("2", "20.0 ± 14.1 (n=2)", "15.0 ± 10.6 (n=2)"),
                   ("100", "state"): ("1", "50.0 ± nan (n=1)", "37.5 ± nan (n=1)"),
                   ("200", "latent"): ("1", "99.0 ± nan (n=1)", "74.2 ± nan (n=1)")}
    assert (tmp_path / "sac_latent.png").stat().st_size > 0
