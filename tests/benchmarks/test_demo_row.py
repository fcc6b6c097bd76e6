"""Demo benchmark: one row from a demo result, loads judged honestly."""

from __future__ import annotations

from benchmarks.demo import row_from


def _result(load_start=None, load_end=None):
    run = {"protocol": "strict", "successes": 9, "episodes": 10, "success_rate": 0.9, "success_ci95": [0.6, 0.98],
           "time_per_plan_s": 1.5, "settings": {"max_steps": 200, "horizon": 10}}
    res = {"cem": run, "random": {**run, "successes": 0, "success_rate": 0.0, "success_ci95": [0.0, 0.28]},
           "heldout": {"latent_nmse_h1": 0.1, "latent_nmse_h5": 0.13, "state_r2_proprio_h1": 0.98},
           "task_dims": list(range(16)), "times_s": {"collect": 10.0, "train": 200.0},
           "settings": {"seed": 0, "episodes": 160, "steps": 1500}}
    if load_start is not None:
        res["provenance"] = {"load1_start": load_start}
        res["load1_end"] = load_end
    return res


def test_row_carries_success_times_and_quietness():
    row = row_from(_result(0.4, 1.2), seed=0)
    assert row["cem_successes"] == 9 and row["random_successes"] == 0 and row["cem_ci95"] == "[0.60, 0.98]"
    assert row["total_s"] == 210.0 and row["train_s"] == 200.0 and row["zs_dims"] == 16
    assert row["loaded"] is False
    assert row_from(_result(0.4, 2.5), seed=0)["loaded"] is True


def test_unknown_load_is_not_claimed_quiet():
    assert row_from(_result(), seed=0)["loaded"] is None
