"""Model or planner: planning episodes paired with the oracle's on the same episodes."""

from __future__ import annotations

import csv
from math import comb

import pytest

from benchmarks import common, oracle_pairs, planning

ROW = {"task": "wall", "protocol": "strict", "method": "tcwm", "settings_id": "abc", "budget": "n100",
       "machine": "m", "seed": 0, "commit": "c", "settings": "horizon=10"}


def _keep(planner: str, method: str, seed: int, successes: list[bool], settings_id: str = "abc") -> None:
    row = {**ROW, "planner": planner, "method": method, "wm_seed": seed, "settings_id": settings_id,
           "successes": sum(successes)}
    key = planning.row_key("wall", "strict", planner, method, seed, settings_id)
    common.keep_row("planning", key, row)
    path = planning.episode_rows(key)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["seed", "success"])
        w.writeheader()
        w.writerows({"seed": 99 + k, "success": str(s)} for k, s in enumerate(successes))


def test_mcnemar_is_the_exact_binomial_test_of_the_discordant_pairs():
    assert oracle_pairs.mcnemar_p(0, 0) == 1.0 and oracle_pairs.mcnemar_p(3, 3) == 1.0
    assert oracle_pairs.mcnemar_p(0, 5) == pytest.approx(2 / 32)
    assert oracle_pairs.mcnemar_p(1, 9) == pytest.approx(2 * (comb(10, 0) + comb(10, 1)) / 2 ** 10)
    assert oracle_pairs.mcnemar_p(9, 1) == oracle_pairs.mcnemar_p(1, 9)


def test_each_model_row_is_paired_episode_by_episode_with_its_seeds_oracle(tmp_path, monkeypatch):
    monkeypatch.setattr(common, "RESULTS", tmp_path)
    assert oracle_pairs.main([]) == []
    T, F = True, False
    _keep("cem", "tcwm", 0, [T, T, F, F, F])
    _keep("oracle", "simulator", 0, [T, F, T, T, F])
    _keep("cem", "tcwm", 1, [F, F, T, T, T])
    _keep("oracle", "simulator", 1, [T, T, T, T, T])
    _keep("random", "none", 0, [F, F, F, F, F])  # a baseline is never paired
    _keep("cem", "tcwm", 2, [T, T, T, T, T])  # no oracle for this seed
    _keep("cem", "tcwm", 0, [T, T, T, T, T], settings_id="other")  # other settings: no oracle
    s0, s1, both = oracle_pairs.main([])
    assert (s0["wm_seed"], s1["wm_seed"], both["wm_seed"]) == (0, 1, "pooled")
    assert [s0[k] for k in oracle_pairs.PAIRS] == [1, 1, 2, 1]
    assert [s1[k] for k in oracle_pairs.PAIRS] == [3, 0, 2, 0]
    assert [both[k] for k in oracle_pairs.PAIRS] == [4, 1, 4, 1] and both["paired_episodes"] == 10
    assert (both["model_successes"], both["oracle_successes"]) == (5, 8)
    assert both["model_limited_share"] == pytest.approx(0.8)
    assert s1["mcnemar_p"] == pytest.approx(0.5) and s0["commit"] == "c"
    assert "oracle_only" in (tmp_path / "oracle_pairs.md").read_text()


def test_an_episode_table_that_disagrees_with_its_row_is_an_error(tmp_path, monkeypatch):
    monkeypatch.setattr(common, "RESULTS", tmp_path)
    _keep("cem", "tcwm", 0, [True, False])
    _keep("oracle", "simulator", 0, [True, True])
    key = planning.row_key("wall", "strict", "cem", "tcwm", 0, "abc")
    path = tmp_path / "planning_runs" / f"{key}.json"
    path.write_text(path.read_text().replace('"successes": 1', '"successes": 2'))
    with pytest.raises(ValueError, match="--rerun"):
        oracle_pairs.main([])
