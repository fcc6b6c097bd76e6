"""SAC benchmark tables: rows of different budgets are never averaged together."""

from __future__ import annotations

import csv
import json

from benchmarks import common, sac_latent


def _row(obs: str, seed: int, steps: int, ret: float) -> dict:
    curve = [{"step": steps // 2, "return_mean": ret / 2, "return_std": 0.0},
             {"step": steps, "return_mean": ret, "return_std": 0.0}]
    return {"task": "reacher", "obs": obs, "seed": seed, "env_steps": steps, "final_return": ret,
            "curve": json.dumps(curve), "wall_s": 1.0, **common.stamp(seed)}


def test_summary_groups_by_task_budget_and_observation(tmp_path, monkeypatch):
    monkeypatch.setattr(common, "RESULTS", tmp_path)
    monkeypatch.setattr(sac_latent, "RESULTS", tmp_path)
    rows = [_row("latent", 0, 100, 10.0), _row("latent", 1, 100, 30.0), _row("state", 0, 100, 50.0),
            _row("latent", 0, 200, 99.0)]
    sac_latent._write(rows)
    summ = list(csv.DictReader((tmp_path / "sac_latent_summary.csv").open()))
    got = {(r["env_steps"], r["obs"]): (r["seeds"], r["return"], r["curve_mean_return"]) for r in summ}
    assert got == {("100", "latent"): ("2", "20.0 ± 14.1 (n=2)", "15.0 ± 10.6 (n=2)"),
                   ("100", "state"): ("1", "50.0 ± nan (n=1)", "37.5 ± nan (n=1)"),
                   ("200", "latent"): ("1", "99.0 ± nan (n=1)", "74.2 ± nan (n=1)")}
    ranges = {(r["env_steps"], r["obs"]): (r["return_range"], r["curve_mean_range"]) for r in summ}
    assert ranges[("100", "latent")] == ("10.0–30.0", "7.5–22.5") and ranges[("200", "latent")] == ("99.0–99.0", "74.2–74.2")
    assert (tmp_path / "sac_latent.png").stat().st_size > 0


def test_steps_per_task_and_for_all():
    import pytest

    tasks = ["reacher", "cheetah"]
    assert sac_latent.parse_steps(["reacher=100000", "cheetah=50000"], tasks) == {"reacher": 100000, "cheetah": 50000}
    assert sac_latent.parse_steps(["5000"], tasks) == {"reacher": 5000, "cheetah": 5000}
    assert sac_latent.parse_steps(["5000", "cheetah=7"], tasks) == {"reacher": 5000, "cheetah": 7}
    with pytest.raises(ValueError, match="no --steps for cheetah: pass --steps cheetah=N"):
        sac_latent.parse_steps(["reacher=10"], tasks)
    with pytest.raises(ValueError, match="expected N or TASK=N"):
        sac_latent.parse_steps(["reacher=x"], tasks)


def test_run_rows_record_cost_load_and_the_settings_each_observation_gets(tmp_path, monkeypatch):
    import argparse

    import agents.sac

    monkeypatch.setattr(common, "RESULTS", tmp_path)
    seen = {}

    def fake_train(cfg):
        seen[cfg.out.rsplit("/", 1)[-1]] = cfg
        curve = [{"step": cfg.total_steps, "return_mean": 1.0, "return_std": 0.0, "wall_s": 4.0}]
        return {"curve": curve, "final_return": 1.0, "wall_s": 4.0, "resumed_from": 0}

    monkeypatch.setattr(agents.sac, "train_sac", fake_train)
    args = argparse.Namespace(work_dir=str(tmp_path / "runs"), episode_steps=250, eval_every=5000, eval_episodes=5,
                              gradient_steps=1, checkpoint_every=10_000, pixel_size=84, frame_stack=3,
                              quiet_wait=0.0, quiet_load=1.0, encoder_backend="onnxruntime")
    (tmp_path / "runs" / "reacher").mkdir(parents=True)
    wm = sac_latent.world_model_of("reacher")
    names = {o: f"{o}-s0-2000000steps" + (f"-wm{wm}" if o == "latent_task" else "")
             for o in ("latent_task", "pixels", "state")}
    for obs, name in names.items():
        (tmp_path / "runs" / "reacher" / name).mkdir()
        row = sac_latent.run_one("reacher", obs, 0, 2_000_000, args)
        assert row["obs"] == obs and row["wall_s"] == 4.0 and row["s_per_1k_steps"] == 4.0 / 2000
        assert {"load1", "load1_end", "loaded"} <= set(row) and "gradient_steps=1" in row["settings"]
        assert row["world_model"] == (wm if obs == "latent_task" else "")
    task, pix, state = (seen[names[o]] for o in ("latent_task", "pixels", "state"))
    assert (task.obs, task.latent) == ("latent", "task")
    assert (pix.frame_stack, pix.pixel_size, state.frame_stack) == (3, 84, 1)
    assert pix.buffer_size == 1_000_000 and pix.checkpoint_every == 10_000 and pix.gradient_steps == 1
    # the encoder backend reaches the latent runs and is recorded only where an encoder runs
    assert task.encoder_backend == "onnxruntime"
    rows = {o: json.loads((tmp_path / "sac_latent_runs" / f"reacher-{names[o]}.json").read_text())
            for o in ("latent_task", "state")}
    assert "encoder_backend=onnxruntime" in rows["latent_task"]["settings"]
    assert "encoder_backend" not in rows["state"]["settings"]
    assert "frame_stack=3" in json.loads((tmp_path / "sac_latent_runs" / "reacher-pixels-s0-2000000steps.json")
                                         .read_text())["settings"]


def test_latent_rows_of_different_world_models_are_never_pooled(tmp_path, monkeypatch):
    monkeypatch.setattr(common, "RESULTS", tmp_path)
    monkeypatch.setattr(sac_latent, "RESULTS", tmp_path)
    rows = [{**_row("latent", 0, 100, 10.0), "world_model": "aaa"}, {**_row("latent", 1, 100, 30.0), "world_model": "aaa"},
            {**_row("latent", 0, 100, 70.0), "world_model": "bbb"}, _row("state", 0, 100, 50.0)]
    sac_latent._write(rows)
    summ = list(csv.DictReader((tmp_path / "sac_latent_summary.csv").open()))
    got = {(r["obs"], r["world_model"]): (r["seeds"], r["return"]) for r in summ}
    assert got == {("latent", "aaa"): ("2", "20.0 ± 14.1 (n=2)"), ("latent", "bbb"): ("1", "70.0 ± nan (n=1)"),
                   ("state", ""): ("1", "50.0 ± nan (n=1)")}


def test_a_latent_row_names_its_world_model_and_refuses_a_missing_checkpoint(tmp_path, monkeypatch):
    import pytest

    from tcwm_gym.world_model.checkpoint import header_digest, read_header

    shipped = sac_latent.world_model_of("reacher")
    assert len(shipped) == 12
    assert sac_latent.run_name("reacher", "latent", 2, 100, shipped) == f"reacher-latent-s2-100steps-wm{shipped}"
    assert sac_latent.run_name("reacher", "state", 2, 100, None) == "reacher-state-s2-100steps"
    monkeypatch.setenv("TCWM_CHECKPOINT_DIR", str(tmp_path))
    with pytest.raises(FileNotFoundError, match="tcwm build-default cheetah"):
        sac_latent.world_model_of("cheetah")
    # another build in the checkpoint folder (here: the Cheetah asset under Reacher's name) is another world model
    import shutil

    from tcwm_gym.envs.model_source import default_checkpoint

    monkeypatch.delenv("TCWM_CHECKPOINT_DIR")
    shutil.copy(default_checkpoint("cheetah"), tmp_path / "reacher.safetensors")
    monkeypatch.setenv("TCWM_CHECKPOINT_DIR", str(tmp_path))
    other = sac_latent.world_model_of("reacher")
    assert other != shipped and other == header_digest(read_header(tmp_path / "reacher.safetensors"), length=12)
