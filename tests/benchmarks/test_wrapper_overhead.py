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
    # the encoder-alone floor: one batched encode of the same real frames, timed in the same rounds
    assert row["torch_encoder_ms_per_img"] > 0
    assert math.isclose(row["torch_floor_ratio"], 1 + row["torch_encoder_ms_per_img"] / row["raw_ms_per_step"])


def test_overhead_row_floor_columns_from_encoder_timings():
    from benchmarks.wrapper_overhead import overhead_row

    row = overhead_row("reacher", 8, {"raw": 40.0, "onnxruntime": 80.0, "onnxruntime:encoder": 24.0},
                       ["onnxruntime"])
    assert row["ort_ratio"] == 2.0 and row["ort_overhead_ms_per_env_step"] == 5.0
    assert row["ort_encoder_ms_per_img"] == 3.0 and row["ort_floor_ratio"] == 1.6
