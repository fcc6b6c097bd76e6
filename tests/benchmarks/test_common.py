"""Benchmark plumbing: stamped rows, CSV + Markdown written together."""

from __future__ import annotations

import csv

from benchmarks import common


def test_write_results_writes_csv_and_markdown(tmp_path, monkeypatch):
    monkeypatch.setattr(common, "RESULTS", tmp_path)
    rows = [{"name": "a", "value": 1.23456, **common.stamp(0, steps=3)},
            {"name": "b", "value": 2.0, **common.stamp(1, steps=3)}]
    csv_path, md_path = common.write_results("demo", rows, "Demo", notes="n")
    got = list(csv.DictReader(csv_path.open()))
    assert [r["name"] for r in got] == ["a", "b"] and got[0]["settings"] == "steps=3" and got[1]["seed"] == "1"
    md = md_path.read_text()
    assert md.startswith("# Demo") and "| a | 1.235 |" in md and "machine" in md
    assert not list(tmp_path.glob("*.tmp"))


def test_stamp_names_machine_commit_and_load():
    s = common.stamp(7, a=1)
    assert s["seed"] == 7 and "cores" in s["machine"] and s["commit"] and s["load1"] >= 0


def test_kept_rows_accumulate_across_runs(tmp_path, monkeypatch):
    monkeypatch.setattr(common, "RESULTS", tmp_path)
    common.keep_row("bench", "b-s1", {"task": "b", "seed": 1})
    common.keep_row("bench", "a-s0", {"task": "a", "seed": 0})
    assert common.kept_row("bench", "a-s0") == {"task": "a", "seed": 0}
    assert common.kept_row("bench", "missing") is None
    rows = common.kept_rows("bench", order=lambda r: -r["seed"])
    assert [r["task"] for r in rows] == ["b", "a"]
    assert not list((tmp_path / "bench_runs").glob("*.tmp"))


def test_grouping_and_mean_std_helpers():
    rows = [{"a": 1, "b": "x"}, {"a": 2, "b": "y"}, {"a": 1, "b": "x"}]
    groups = common.group_rows(rows, "a", "b")
    assert list(groups) == [(1, "x"), (2, "y")] and len(groups[(1, "x")]) == 2
    # Sample std (ddof 1) and the count of finite values.
    assert common.mean_std([1.0, 3.0, float("nan")]) == "2.00 ± 1.41 (n=2)"
    assert common.mean_std([float("nan")]) == "nan" and common.mean_std([2.0], digits=1) == "2.0 ± nan (n=1)"
    assert common.rank("b", ["a", "b"]) == 1 and common.rank("z", ["a", "b"]) == 2
