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
