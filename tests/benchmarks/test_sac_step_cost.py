"""SAC step-cost benchmark: real envs and SB3 models, tiny batches."""

from __future__ import annotations

import math

import pytest

from benchmarks import sac_step_cost


def test_cost_row_projects_the_issue_budget():
    row = sac_step_cost.cost_row("cheetah", "pixels", (9, 84, 84), env_s=0.01, update_s=0.99)
    assert row["obs_shape"] == "9x84x84" and row["budget_steps"] == 50_000
    assert row["ms_per_step"] == pytest.approx(1000.0)
    assert row["projected_h"] == pytest.approx(50_000 / 3600)
    assert math.isnan(sac_step_cost.cost_row("wall", "state", (4,), 0.1, 0.1)["projected_h"])


def test_rows_for_state_z_s_and_stacked_pixels_on_the_real_env(capsys):
    rows = sac_step_cost.main(["--tasks", "reacher", "--obs", "state", "latent_task", "pixels", "--fill", "12",
                               "--batch-size", "4",
                               "--updates", "2", "--rounds", "2", "--quiet-wait", "0", "--no-write"])
    got = {r["obs"]: r for r in rows}
    assert got["pixels"]["obs_shape"] == "9x84x84" and got["state"]["obs_shape"] != "9x84x84"
    from tcwm_gym.envs.model_source import default_checkpoint
    from tcwm_gym.world_model.checkpoint import read_header

    z_s = len(read_header(default_checkpoint("reacher"))["task_dims"])  # the shipped checkpoint's z^s block
    assert got["latent_task"]["obs_shape"] == str(z_s) and z_s < 64
    assert all(r["update_ms_per_step"] > 0 and r["env_ms_per_step"] > 0 for r in rows)
    assert all(r["budget_steps"] == 100_000 and {"load1", "load1_end", "commit"} <= set(r) for r in rows)
    assert "h per run" in capsys.readouterr().out


def test_refuses_a_fill_smaller_than_one_batch():
    with pytest.raises(SystemExit):
        sac_step_cost.main(["--tasks", "reacher", "--obs", "state", "--fill", "10", "--batch-size", "64", "--no-write"])
