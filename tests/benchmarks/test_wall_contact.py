"""Wall-contact benchmark: the simulator truth of each case and the model's error columns."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks import common, wall_contact
from tcwm_gym.tasks import make_task
from tcwm_gym.tasks.wall import DOT_RADIUS, WALL_HALF_WIDTH, WALL_X


@pytest.fixture(scope="module")
def wall():
    t = make_task("wall", image_size=16)
    t.reset(seed=0)
    return t


def test_pushing_into_the_wall_stops_at_its_face_and_free_motion_does_not(wall):
    face = WALL_X + WALL_HALF_WIDTH + DOT_RADIUS
    push = wall_contact.true_rollouts(wall, "push_left", 12, frameskip=5)
    assert push["xy"].shape == (12, wall_contact.K, 2) and push["actions"].shape == (12, wall_contact.K, 10)
    assert np.allclose(push["xy"][:, -1, 0], face)
    free = wall_contact.true_rollouts(wall, "free", 12, frameskip=5)
    moved = free["proprio"][:, 0] - free["xy"][:, -1, 0]
    assert np.all(moved > 0.5 * wall_contact.K)  # slow, unobstructed motion to the left
    again = wall_contact.true_rollouts(wall, "push_left", 12, frameskip=5)
    assert np.array_equal(again["xy"], push["xy"])


def test_rows_for_a_tiny_checkpoint(wall_checkpoint, tmp_path, monkeypatch):
    monkeypatch.setattr(common, "RESULTS", tmp_path / "results")
    monkeypatch.setattr(wall_contact, "RESULTS", tmp_path / "results")
    ckpt, _ = wall_checkpoint
    rows = wall_contact.main(["--checkpoints", str(ckpt), "--labels", "tiny", "--n", "6"])
    assert [r["case"] for r in rows] == list(wall_contact.CASES)
    for r in rows:
        assert len(r["x_error_per_step"]) == wall_contact.K and np.isfinite(r["x_error_last"])
        assert 0.0 <= r["frac_off_last"] <= 1.0 and r["x_error_last"] == pytest.approx(r["x_error_per_step"][-1], abs=1e-3)
    assert (tmp_path / "results" / "wall_contact.png").stat().st_size > 0
    with pytest.raises(SystemExit, match="one label each"):
        wall_contact.main(["--checkpoints", str(ckpt), "--labels", "a", "b"])


def test_dataset_contact_counts_frames_at_the_wall_face(tmp_path, monkeypatch):
    from tcwm_gym.data.collect import CollectConfig, collect

    monkeypatch.setattr(common, "RESULTS", tmp_path / "results")
    out = {}
    for policy in ("random", "drift"):
        path = tmp_path / f"{policy}.h5"
        collect(CollectConfig(task="wall", episodes=12, max_steps=60, out=str(path), policy=policy, image_size=16),
                progress=False)
        out[policy] = wall_contact.dataset_contact(path, policy)
    assert out["drift"]["policy"] == "drift" and out["random"]["episodes"] == 12
    assert 0.0 <= out["random"]["frames_at_wall_face"] < out["drift"]["frames_at_wall_face"] <= 1.0
    wall_contact.main(["--datasets", str(tmp_path / "drift.h5"), "--dataset-labels", "d"])
    assert (tmp_path / "results" / "wall_contact_data.md").read_text().count("| d |") == 1
