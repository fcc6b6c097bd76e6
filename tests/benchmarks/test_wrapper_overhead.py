"""Wrapper-overhead benchmark: a smoke run's rows carry the quiet guard's load / machine / loaded columns."""

from __future__ import annotations

import math

from benchmarks.wrapper_overhead import main


def test_smoke_rows_are_timed_through_the_guard():
    rows = main(["--tasks", "wall", "--num-envs", "1", "--steps", "2", "--rounds", "1", "--backends", "torch",
                 "--no-write", "--quiet-wait", "0"])
    (row,) = rows
    assert row["torch_ms_per_step"] > 0 and math.isclose(row["torch_ratio"],
                                                         row["torch_ms_per_step"] / row["raw_ms_per_step"])
    assert isinstance(row["loaded"], bool) and row["load1"] >= 0 and row["load1_end"] >= 0
    assert "cores" in row["machine"] and row["quiet_wait_s"] == 0.0
