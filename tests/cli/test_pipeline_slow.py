"""Slow end-to-end runs of the real pipeline (real simulator, real encoder weights)."""

from __future__ import annotations

import json

import pytest

from tcwm_gym.cli import main


@pytest.mark.slow
def test_build_default_end_to_end(tmp_path, capsys):
    out = tmp_path / "wall.safetensors"
    assert main(["build-default", "wall", "--work-dir", str(tmp_path / "work"), "--out", str(out),
                 "--episodes", "6", "--steps", "4", "--no-progress"]) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    from tcwm_gym.world_model.checkpoint import read_header

    head = read_header(out)
    assert res["size_mb"] < 5 and head["recipe"]["command"].startswith("tcwm build-default wall")
    assert "heldout" in head["metrics"] and head["encoder"]["name"] == "efficientnet-lite0"


@pytest.mark.slow
def test_demo_end_to_end(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path / "demo"), "--episodes", "8", "--steps", "4", "--vis-steps", "4",
                 "--plan-episodes", "1"]) == 0
    res = json.loads((tmp_path / "demo" / "demo_result.json").read_text())
    assert 0.0 <= res["cem"]["success_rate"] <= 1.0 and (tmp_path / "demo" / "plan" / "episodes.png").exists()
