"""Recipe trials: rows come from a run's header and its eval metrics; a run without eval is refused."""

from __future__ import annotations

import json

import pytest

from benchmarks import common, recipe_trials


def _run(folder, pe, r2_h1, evaluated=True):
    folder.mkdir(parents=True)
    head = {"task": "can", "model": {"frameskip": 2, "proprio_emb_dim": pe, "d_z": 64, "d_s": 16},
            "train": {"steps": 3000, "lr": 2e-3, "minutes": 12.0, "load1": 1.0, "commit": "abc",
                      "dataset_size": {"episodes": 100, "frames": 13710}}}
    (folder / "best.json").write_text(json.dumps(head))
    if evaluated:
        (folder / "eval").mkdir()
        summary = {"probe_r2": {"proprio": 0.9}, "latent_nmse_h1": 0.06, "latent_nmse_h5": 0.1,
                   "state_r2_proprio_h1": r2_h1, "state_r2_proprio_h5": 0.7, "a4_partial_alignment": {"z_s_dims": 16}}
        (folder / "eval" / "metrics.json").write_text(json.dumps({"summary": summary}))
    return folder


def test_rows_are_kept_per_label_and_read_from_the_runs(tmp_path, monkeypatch):
    monkeypatch.setattr(common, "RESULTS", tmp_path / "results")
    a, b = _run(tmp_path / "a", 16, 0.73), _run(tmp_path / "b", 48, 0.80)
    rows = recipe_trials.main(["--runs", str(a), str(b), "--labels", "pe16", "pe48"])
    assert [(r["label"], r["proprio_emb_dim"], r["r2_h1"]) for r in rows] == [("pe16", 16, 0.73), ("pe48", 48, 0.80)]
    assert rows[0]["probe_r2_proprio_encoded"] == 0.9 and rows[0]["episodes"] == 100
    assert "pe48" in (tmp_path / "results" / "recipe_trials.md").read_text()
    # a later trial adds to the table
    rows = recipe_trials.main(["--runs", str(_run(tmp_path / "c", 64, 0.81)), "--labels", "pe64"])
    assert [r["label"] for r in rows] == ["pe16", "pe48", "pe64"]


def test_a_run_without_eval_or_a_label_mismatch_is_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(common, "RESULTS", tmp_path / "results")
    run = _run(tmp_path / "a", 16, 0.73, evaluated=False)
    with pytest.raises(FileNotFoundError, match="tcwm eval"):
        recipe_trials.main(["--runs", str(run), "--labels", "pe16"])
    with pytest.raises(SystemExit):
        recipe_trials.main(["--runs", str(run), "--labels", "x", "y"])
    assert "one --labels entry per run" in capsys.readouterr().err
