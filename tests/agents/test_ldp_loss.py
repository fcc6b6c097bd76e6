"""The LDP loss curve: block means and the files written next to a planner."""

from __future__ import annotations

from agents.ldp_loss import loss_curve, write_loss_curve


def test_loss_curve_averages_blocks_of_steps():
    rows = loss_curve({"planner": [4.0, 2.0, 1.0, 1.0, 0.5], "idm": [2.0, 2.0, 1.0, 1.0, 3.0]}, every=2)
    assert [r["step"] for r in rows] == [2, 4, 5]
    assert [r["planner_loss"] for r in rows] == [3.0, 1.0, 0.5] and rows[2]["idm_loss"] == 3.0


def test_write_loss_curve_writes_csv_and_plot(tmp_path):
    hist = {"planner": [float(v) for v in range(1, 301)], "idm": [1.0] * 300}
    write_loss_curve(hist, tmp_path)
    lines = (tmp_path / "loss.csv").read_text().splitlines()
    assert lines[0] == "step,planner_loss,idm_loss" and len(lines) == 1 + 100
    assert lines[-1].split(",")[0] == "300"
    assert (tmp_path / "loss.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
