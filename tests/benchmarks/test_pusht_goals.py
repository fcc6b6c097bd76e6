"""The Push-T goal-difficulty benchmark: its demands, its reference pushers and its tables."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from benchmarks import common, pusht_goals
from tcwm_gym.tasks.pusht import GOAL_STEPS, PushTTask


def test_goal_demands_wrap_the_angle():
    start = np.array([100.0, 100.0, 200.0, 200.0, 0.1, 0, 0, 0, 0, 0])
    goal = np.array([103.0, 104.0, 230.0, 240.0, 2 * np.pi - 0.1, 0, 0, 0, 0, 0])
    d = pusht_goals.goal_demands(start, goal)
    assert d["block_moved_px"] == pytest.approx(50.0)
    assert d["pusher_moved_px"] == pytest.approx(5.0)
    assert d["block_turned_deg"] == pytest.approx(np.degrees(0.2))


def test_zone_reference_with_the_goal_samplers_noise_replays_the_goal():
    task = PushTTask(image_size=32)
    task.reset(seed=3)
    start = task.get_state()
    goal = task.sample_goal(np.random.default_rng(11))
    np.testing.assert_array_equal(task.get_state(), start)  # sampling left the start untouched
    # The same noise as the sampler's: the very rollout that drew the goal, so it is reached by step 25.
    hit = pusht_goals.run_reference(task, start, goal, "scripted-zone", 11, max_steps=GOAL_STEPS)
    assert hit is not None and hit <= GOAL_STEPS
    assert task.target_block_pose().tolist() != goal[2:5].tolist()  # the goal is not left active
    with pytest.raises(ValueError, match="unknown reference"):
        pusht_goals.run_reference(task, start, goal, "oracle", 0, max_steps=5)
    task.close()


def test_summarise_counts_successes_with_their_interval():
    eps = [{"scripted-zone": s, "block_moved_px": 10.0 * i, "block_turned_deg": 1.0, "pusher_moved_px": 2.0,
            "block_placed_at_start": i == 0} for i, s in enumerate([5, None, 30, None])]
    row = pusht_goals.summarise(eps, "scripted-zone")
    assert (row["successes"], row["episodes"], row["within_25_steps"]) == (2, 4, 1)
    assert row["median_steps_to_goal"] == 17.5 and row["median_block_moved_px"] == 15.0
    assert 0 < row["ci95_low"] < 0.5 < row["ci95_high"] < 1 and row["block_placed_at_start"] == 1


def test_main_writes_one_row_per_reference(tmp_path, monkeypatch):
    for mod in (common, pusht_goals):
        monkeypatch.setattr(mod, "RESULTS", tmp_path)
    rows = pusht_goals.main(["--episodes", "2", "--max-steps", "6", "--no-progress"])
    assert [r["reference"] for r in rows] == list(pusht_goals.REFERENCES)
    assert all(r["episodes"] == 2 and r["commit"] and "max_steps=6" in r["settings"] for r in rows)
    with (tmp_path / "pusht_goals_runs" / "episodes.csv").open() as fh:
        eps = list(csv.DictReader(fh))
    assert [int(e["seed"]) for e in eps] == [99, 100]
    assert (tmp_path / "pusht_goals.md").read_text().count("| scripted-") == 2
