"""Training-speed benchmark: reading the held-out curve and the first step at the target."""

from __future__ import annotations

import math

from benchmarks.train_speed import SCHEDULES, curve, first_below


def test_curve_reads_only_validation_rows(tmp_path):
    log = tmp_path / "log.csv"
    log.write_text("split,passes,step,minutes,lr,nmse_h1,total\n"
                   "train,0.1,50,0.2,0.001,,1.0\n"
                   "val,0.2,100,0.4,,0.30,0.9\n"
                   "train,0.3,150,0.6,0.001,,0.8\n"
                   "val,0.4,200,0.8,,0.09,0.7\n")
    assert curve(log) == [(100, 0.4, 0.30), (200, 0.8, 0.09)]


def test_first_below_target():
    pts = [(100, 1.0, 0.3), (200, 2.0, 0.1), (300, 3.0, 0.05)]
    assert first_below(pts, 0.10) == (200.0, 2.0)
    step, minutes = first_below(pts, 0.01)
    assert math.isnan(step) and math.isnan(minutes)


def test_schedules_differ_only_in_the_schedule_and_sparsity():
    # Same model size, batch and data for both: only LR / budget (and the old L1) change.
    assert set(SCHEDULES) == {"before", "recipe"}
    for s in SCHEDULES.values():
        assert set(s["train"]) <= {"lr", "steps"} and set(s["model"]) <= {"zs_select", "l1_g"}
