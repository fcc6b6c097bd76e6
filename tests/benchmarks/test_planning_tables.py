"""Planning benchmark: its rows (both protocols, CEM / random / oracle / LDP), their keys, the
summary over seeds with pooled Wilson intervals and anchors, and the side-by-side plan timing."""

from __future__ import annotations

import csv
import json
import shutil

import pytest

from agents.common import wilson_interval
from benchmarks import common, planning, planning_ldp, planning_models, planning_tables, planning_timing
from conftest import TINY_MODEL, build_wall_checkpoint

TINY = ["--samples", "8", "--topk", "2", "--iterations", "1", "--horizon", "2", "--execute", "2", "--goal-h", "2",
        "--max-replans", "2",
        "--max-steps", "8", "--episodes", "2", "--quiet-wait", "0"]


def _row(method: str, seed: int, successes: int, t: float, protocol: str = "dinowm", planner: str = "cem",
         episodes: int = 4) -> dict:
    return {"task": "wall", "protocol": protocol, "planner": planner, "method": method, "wm_seed": seed,
            "settings_id": "abc", "budget": "n8-i1", "episodes": episodes, "successes": successes,
            "success_rate": successes / episodes, "time_per_plan_s": t, "env_steps_mean": 5.0,
            "sim_feedback": protocol == "dinowm", "horizon": 5, "execute": 5, "max_steps": 100, "wm_steps": 250 + seed,
            "schema": planning.SCHEMA, **common.stamp(seed)}


@pytest.fixture(scope="module")
def wm_runs(tmp_path_factory):
    """A world-model benchmark tree for task wall, seed 0: a tiny TC-WM and a tiny DINO-WM."""
    from tcwm_gym.world_model.train import TrainConfig, train

    root = tmp_path_factory.mktemp("bench_wm")
    ckpt, ds = build_wall_checkpoint(root / "tcwm")
    runs = root / "runs"
    shutil.copytree(ckpt.parent, runs / "wall" / "tcwm-s0")
    cfg = TrainConfig(dataset=str(ds), cache=str(ds.with_name("dots.random.emb.h5")), out=str(runs / "wall" /
                      "dinowm-s0"), steps=3, batch_size=8, val_batches=1, vis_steps=0)
    train(cfg, {**TINY_MODEL, "method": "dinowm"}, progress=False)
    return runs


@pytest.fixture
def results(tmp_path, monkeypatch):
    """Kept rows and tables go to a temporary results folder."""
    for mod in (common, planning_tables):
        monkeypatch.setattr(mod, "RESULTS", tmp_path)
    return tmp_path


def test_summary_gives_mean_std_over_seeds_and_the_pooled_wilson_interval():
    rows = [_row("tcwm", 0, 2, 1.0), _row("tcwm", 1, 4, 3.0), _row("dinowm", 0, 0, 4.0)]
    summ = {r["method"]: r for r in planning_tables.summarise(rows)}
    tc = summ["tcwm"]
    assert tc["seeds"] == 2 and tc["success_over_seeds"] == "0.75 ± 0.35 (n=2)"
    assert (tc["successes"], tc["episodes"], tc["success_pooled"]) == (6, 8, 0.75)
    assert (tc["ci95_low"], tc["ci95_high"]) == pytest.approx(wilson_interval(6, 8))
    assert tc["time_per_plan_s"] == "2.00 ± 1.41 (n=2)" and tc["wm_steps"] == "250–251"
    assert summ["dinowm"]["success_over_seeds"] == "0.00 ± nan (n=1)" and summ["dinowm"]["ci95_high"] > 0


def test_a_several_plan_ldp_row_sits_right_after_its_one_plan_row():
    names = ["random", "ldp-nogoal-k16", "nn", "ldp-nogoal-k4", "ldp-nogoal", "ldp"]
    rows = [{**_row("tcwm", 0, 1, 0.1, protocol="strict", planner=n), "task": "lift"} for n in names]
    assert [r["planner"] for r in sorted(rows, key=planning_tables.order)] == [
        "ldp", "ldp-nogoal", "ldp-nogoal-k4", "ldp-nogoal-k16", "nn", "random"]


def test_max_load_counts_the_load_at_the_end_of_a_row():
    """A row started on a quiet machine and finished on a busy one is not reported as quiet."""
    quiet_start = {**_row("tcwm", 0, 1, 1.0), "load1_start": 0.7, "load1": 0.7, "load1_end": 4.21}
    assert planning_tables.summarise([quiet_start])[0]["max_load1"] == 4.21
    assert planning_tables.max_load([{"load1": 1.5}, {"load1": "2.5", "load1_end": ""}]) == 2.5


def test_published_anchor_only_beside_the_protocol_it_was_measured_under():
    rows = [_row("tcwm", 0, 2, 1.0), _row("tcwm", 0, 2, 1.0, protocol="strict"),
            _row("none", 0, 1, 0.0, planner="random")]
    summ = {(r["protocol"], r["planner"]): r for r in planning_tables.summarise(rows)}
    assert summ["dinowm", "cem"]["published"] == 0.96 and "DINO-WM" in summ["dinowm", "cem"]["published_setup"]
    assert summ["strict", "cem"]["published"] == "" and summ["dinowm", "random"]["published"] == ""
    assert planning_tables.anchor("lift", "strict", "ldp-nogoal")[0] == 0.69
    assert planning_tables.anchor("lift", "dinowm", "ldp")[0] == ""


def test_rows_of_another_schema_are_left_out_of_the_tables(results):
    pytest.importorskip("matplotlib")
    old = {k: v for k, v in _row("tcwm", 0, 1, 1.0).items() if k != "schema"}
    planning_tables.write_tables([old, _row("tcwm", 1, 2, 1.0), _row("dinowm", 1, 0, 5.0)])
    runs = (results / "planning.csv").read_text().splitlines()
    assert len(runs) == 3 and (results / "planning.png").stat().st_size > 0
    summary = (results / "planning_summary.md").read_text()
    assert "published_setup" in summary and "0.50 ± nan (n=1)" in summary and "simulator feedback" in summary


def test_keys_separate_protocols_and_settings_and_every_planner_of_a_task_shares_them():
    args = planning.parser().parse_args(TINY)
    a, b = planning.requested(args, "dinowm", False), planning.requested(args, "strict", False)
    assert planning.settings_id(a) != planning.settings_id(b) and a["schema"] == planning.SCHEMA
    more = planning.parser().parse_args([*TINY, "--samples", "16"])
    assert planning.settings_id(planning.requested(more, "dinowm", False)) != planning.settings_id(a)
    cells = planning.cells(args)
    assert {c[1] for c in cells} == {"dinowm", "strict"}  # both protocols by default
    assert {(c[2], c[3]) for c in cells} == {("cem", "tcwm"), ("cem", "dinowm"), ("random", "none"),
                                             ("oracle", "simulator")}
    ldp = planning.cells(planning.parser().parse_args(["--cem-tasks", "--ldp-tasks", "lift", "--seeds", "0"]))
    assert {c[2] for c in ldp} == {"ldp", "ldp-nogoal", "random"}  # no oracle without a goal-state distance
    only = planning.cells(planning.parser().parse_args(["--cem-tasks", "--ldp-tasks", "lift", "--seeds", "0",
                                                        "--protocol", "strict", "--methods", "tcwm",
                                                        "--no-ldp-goal"]))
    assert [c[2] for c in only] == ["ldp-nogoal", "random"]
    nn = planning.cells(planning.parser().parse_args(["--cem-tasks", "--ldp-tasks", "lift", "--seeds", "0",
                                                      "--protocol", "strict", "--methods", "tcwm", "--no-ldp-goal",
                                                      "--ldp-nn", "frame", "demo", "actions"]))
    assert [c[2] for c in nn] == ["ldp-nogoal", "nn", "nn-demo", "nn-actions", "random"]
    replay = planning.cells(planning.parser().parse_args(["--cem-tasks", "--ldp-tasks", "lift", "--seeds", "0",
                                                          "--protocol", "strict", "--methods", "tcwm",
                                                          "--no-ldp-goal", "--no-ldp-nogoal", "--ldp-nn", "frame",
                                                          "probe", "--nn-replay", "--baselines"]))
    assert [c[2] for c in replay] == ["nn-replay", "nn-probe-replay"]
    assert [planning.nn_mode(c[2]) for c in replay] == ["frame", "probe"]
    loop = planning.cells(planning.parser().parse_args(["--cem-tasks", "--ldp-tasks", "lift", "--seeds", "0",
                                                        "--protocol", "strict", "--methods", "tcwm", "--no-ldp-goal",
                                                        "--no-ldp-nogoal", "--ldp-nn", "actions", "--nn-replay",
                                                        "--nn-open-loop", "--baselines"]))
    assert [c[2] for c in loop] == ["nn-actions-replay-open"] and planning.nn_mode(loop[0][2]) == "actions"
    rel = planning.cells(planning.parser().parse_args(["--cem-tasks", "--ldp-tasks", "lift", "--seeds", "0",
                                                       "--protocol", "strict", "--methods", "tcwm", "--no-ldp-goal",
                                                       "--no-ldp-nogoal", "--ldp-nn", "actions", "probe", "--nn-label",
                                                       "relative", "--nn-replay", "--baselines"]))
    assert [c[2] for c in rel] == ["nn-actions-replay", "nn-probe-rel-replay"]  # the label is the probe's only
    assert planning.nn_mode("nn-probe-rel-replay") == "probe"


def test_rows_of_both_protocols_record_what_ran_and_are_reused(results, wm_runs, monkeypatch):
    args = planning.parser().parse_args([*TINY, "--wm-runs", str(wm_runs)])
    rows = {}
    for protocol in ("dinowm", "strict"):
        for planner, method in (("cem", "tcwm"), ("cem", "dinowm"), ("random", "none"), ("oracle", "simulator")):
            rows[protocol, planner, method] = planning.run_row("wall", protocol, planner, method, 0, args)
    for (protocol, planner, method), r in rows.items():
        assert r["protocol"] == protocol and r["episodes"] == 2 and 0 <= r["successes"] <= 2
        assert (r["ci95_low"], r["ci95_high"]) == pytest.approx(wilson_interval(r["successes"], 2))
        assert r["sim_feedback"] == (protocol == "dinowm" and planner != "random")
        assert r["agent_seed"] == 0 and r["load1_start"] >= 0 and "load1" in r and r["time_per_plan_s"] >= 0
        assert r["load1_start"] == r["load1"] and {"load1_end", "loaded", "quiet_wait_s"} <= set(r)  # the guard's
        assert r["wm_steps"] == (3 if method == "dinowm" else 4)  # the checkpoint header's train.step
    cem = rows["strict", "cem", "tcwm"]
    assert (cem["horizon"], cem["execute"], cem["max_steps"]) == (2, 2, 8) and "samples=8" in cem["settings"]
    assert "samples" not in rows["strict", "random", "none"]["settings"]
    assert rows["dinowm", "cem", "tcwm"]["execute"] == 2  # dinowm executes the whole plan (goal_h=2 here)
    # A second invocation reuses the kept row (same settings, same checkpoint) without planning.
    monkeypatch.setattr("agents.plan_eval.run_plan_eval", lambda *a, **k: pytest.fail("planned again"))
    assert planning.run_row("wall", "strict", "cem", "tcwm", 0, args) == cem
    assert len(list((results / "planning_runs").glob("*.json"))) == 8
    # Each row's episodes are committed beside it, and no partial log is left once the row is kept.
    episodes = sorted((results / "planning_runs").glob("*.episodes.csv"))
    assert len(episodes) == 8 and not list((results / "planning_runs").glob("*.partial.jsonl"))
    per_episode = list(csv.DictReader(planning.episode_rows(f"wall-strict-cem-tcwm-s0-{cem['settings_id']}").open()))
    assert len(per_episode) == 2 and sum(r["success"] == "True" for r in per_episode) == cem["successes"]


def test_ldp_rows_record_the_ldp_settings_not_cems(results, wm_runs):
    args = planning.parser().parse_args([*TINY, "--cem-tasks", "--ldp-tasks", "wall", "--wm-runs", str(wm_runs),
                                         "--ldp-steps", "5", "--ldp-horizon", "3", "--ldp-execute", "2",
                                         "--ldp-diffusion-steps", "4", "--max-steps", "6"])
    r = planning.run_row("wall", "strict", "ldp-nogoal", "tcwm", 0, args)
    assert (r["horizon"], r["execute"]) == (3, 2) and r["planner"] == "ldp-nogoal"
    assert "diffusion_steps=4" in r["settings"] and "train_steps=5" in r["settings"]
    assert "goal_image=False" in r["settings"] and "samples" not in r["settings"]
    assert "condition=plan" in r["settings"] and "-c" not in r["budget"]
    curve = results / "ldp_curves" / f"wall-strict-ldp-nogoal-tcwm-s0-{r['settings_id']}_loss.csv"
    assert curve.read_text().splitlines()[-1].startswith("5,")  # the planner's loss curve, kept with the rows
    rand = planning.run_row("wall", "strict", "random", "none", 0, args)
    assert rand["execute"] == 2 and rand["settings_id"] == r["settings_id"]  # same budget as LDP's
    # The retrieval planner reuses the no-goal planner's IDM (no second training) under the same settings.
    before = sorted((wm_runs / "wall" / "tcwm-s0").glob("ldp-*"))
    nn = planning.run_row("wall", "strict", "nn", "tcwm", 0, args)
    assert nn["planner"] == "nn" and nn["settings_id"] == r["settings_id"] and nn["execute"] == 2
    assert "goal_image=False" in nn["settings"] and sorted((wm_runs / "wall" / "tcwm-s0").glob("ldp-*")) == before
    for name in ("nn-demo", "nn-actions", "nn-demo-replay", "nn-demo-replay-open"):
        other = planning.run_row("wall", "strict", name, "tcwm", 0, args)
        assert other["planner"] == name and other["settings_id"] == nn["settings_id"]
        assert (results / "planning_runs" / f"wall-strict-{name}-tcwm-s0-{nn['settings_id']}.json").exists()
        summary = wm_runs / "wall" / "tcwm-s0" / f"plan-strict-{name}-{nn['settings_id']}" / "summary.json"
        config = json.loads(summary.read_text())["config"]
        assert (config["nn_mode"], config.get("nn_replay", False), config.get("nn_open_loop", False)) == (
            planning.nn_mode(name), "-replay" in name, name.endswith("-open"))  # as run
    # Another H_a is another row, evaluated with the planner already trained (H_a is not in its weights).
    ldp_dirs = sorted(p.name for p in (wm_runs / "wall" / "tcwm-s0").glob("ldp-*"))
    args1 = planning.parser().parse_args([*TINY, "--cem-tasks", "--ldp-tasks", "wall", "--wm-runs", str(wm_runs),
                                          "--ldp-steps", "5", "--ldp-horizon", "3", "--ldp-execute", "1",
                                          "--ldp-diffusion-steps", "4", "--max-steps", "6"])
    r1 = planning.run_row("wall", "strict", "ldp-nogoal", "tcwm", 0, args1)
    assert r1["execute"] == 1 and r1["settings_id"] != r["settings_id"]
    assert sorted(p.name for p in (wm_runs / "wall" / "tcwm-s0").glob("ldp-*")) == ldp_dirs
    # Patch conditioning trains its own planner and is its own row; the default rows keep their ids.
    args2 = planning.parser().parse_args([*TINY, "--cem-tasks", "--ldp-tasks", "wall", "--wm-runs", str(wm_runs),
                                          "--ldp-steps", "5", "--ldp-horizon", "3", "--ldp-execute", "2",
                                          "--ldp-diffusion-steps", "4", "--max-steps", "6", "--ldp-condition",
                                          "patches"])
    r2 = planning.run_row("wall", "strict", "ldp-nogoal", "tcwm", 0, args2)
    assert "condition=patches" in r2["settings"] and "-cpatches-" in r2["budget"]
    assert r2["settings_id"] not in (r["settings_id"], r1["settings_id"])
    assert len(list((wm_runs / "wall" / "tcwm-s0").glob("ldp-*"))) == len(ldp_dirs) + 1


def test_ldp_plan_samples_are_rows_of_their_own_on_the_same_trained_planner(results, wm_runs):
    base = [*TINY, "--cem-tasks", "--ldp-tasks", "wall", "--wm-runs", str(wm_runs), "--ldp-steps", "5",
            "--ldp-horizon", "3", "--ldp-execute", "2", "--ldp-diffusion-steps", "4", "--max-steps", "6"]
    args = planning.parser().parse_args([*base, "--no-ldp-goal", "--ldp-samples", "1", "4", "--methods", "tcwm",
                                         "--seeds", "0", "--baselines", "random", "--protocol", "strict"])
    assert [c[2] for c in planning.cells(args)] == ["ldp-nogoal", "ldp-nogoal-k4", "random"]  # K = 1 is the plain row
    only_k = planning.parser().parse_args([*base, "--no-ldp-goal", "--ldp-samples", "4", "--no-ldp-one-plan",
                                           "--methods", "tcwm", "--seeds", "0", "--baselines", "--protocol", "strict"])
    assert [c[2] for c in planning.cells(only_k)] == ["ldp-nogoal-k4"]
    plain = planning.run_row("wall", "strict", "ldp-nogoal", "tcwm", 0, args)
    dirs = sorted((wm_runs / "wall" / "tcwm-s0").glob("ldp-*"))
    r = planning.run_row("wall", "strict", "ldp-nogoal-k4", "tcwm", 0, args)
    assert r["planner"] == "ldp-nogoal-k4" and r["settings_id"] == plain["settings_id"]  # one group with random
    assert "plan_samples=4" in r["settings"] and "plan_samples" not in plain["settings"]
    assert sorted((wm_runs / "wall" / "tcwm-s0").glob("ldp-*")) == dirs  # no second training
    summary = wm_runs / "wall" / "tcwm-s0" / f"plan-strict-ldp-nogoal-k4-{r['settings_id']}" / "summary.json"
    assert json.loads(summary.read_text())["config"]["ldp_samples"] == 4  # as run
    assert planning.ldp_variant("ldp-k16") == ("ldp", 16) and planning.ldp_variant("ldp") == ("ldp", None)
    with pytest.raises(ValueError, match="LDP row name"):
        planning.ldp_variant("ldp-nogoal-x")


def test_model_checked_ldp_rows_choose_by_the_world_model_on_the_same_trained_planner(results, wm_runs):
    base = [*TINY, "--cem-tasks", "--ldp-tasks", "wall", "--wm-runs", str(wm_runs), "--ldp-steps", "5",
            "--ldp-horizon", "3", "--ldp-execute", "2", "--ldp-diffusion-steps", "4", "--max-steps", "6"]
    args = planning.parser().parse_args([*base, "--no-ldp-goal", "--ldp-samples", "4", "--no-ldp-one-plan",
                                         "--ldp-select", "model", "--methods", "tcwm", "--seeds", "0", "--baselines",
                                         "--protocol", "strict"])
    assert [c[2] for c in planning.cells(args)] == ["ldp-nogoal-k4-mc"]
    medoid = planning.run_row("wall", "strict", "ldp-nogoal-k4", "tcwm", 0, args)
    dirs = sorted((wm_runs / "wall" / "tcwm-s0").glob("ldp-*"))
    r = planning.run_row("wall", "strict", "ldp-nogoal-k4-mc", "tcwm", 0, args)
    assert r["settings_id"] == medoid["settings_id"] and sorted((wm_runs / "wall" / "tcwm-s0").glob("ldp-*")) == dirs
    assert "plan_select=model" in r["settings"] and "plan_select" not in medoid["settings"]
    summary = wm_runs / "wall" / "tcwm-s0" / f"plan-strict-ldp-nogoal-k4-mc-{r['settings_id']}" / "summary.json"
    assert json.loads(summary.read_text())["config"]["ldp_select"] == "model"
    assert planning.ldp_variant("ldp-nogoal-k64-mc") == ("ldp-nogoal", 64)
    assert [planning.ldp_selection(n) for n in ("ldp-k8-mc", "ldp-k8", "ldp")] == ["model", "medoid", "medoid"]
    with pytest.raises(ValueError, match="LDP row name"):
        planning.ldp_variant("ldp-nogoal-mc")  # a choice among one plan


def _plain_ldp_row(wm_runs):
    """The tiny no-goal Wall LDP row's arguments and the row itself, the baseline of a planner variant."""
    base = [*TINY, "--cem-tasks", "--ldp-tasks", "wall", "--wm-runs", str(wm_runs), "--ldp-steps", "5",
            "--ldp-horizon", "3", "--ldp-execute", "2", "--ldp-diffusion-steps", "4", "--max-steps", "6",
            "--no-ldp-goal", "--methods", "tcwm", "--seeds", "0", "--baselines", "--protocol", "strict"]
    return base, planning.run_row("wall", "strict", "ldp-nogoal", "tcwm", 0, planning.parser().parse_args(base))


def test_a_proprio_readout_planner_is_its_own_planner_and_rows(results, wm_runs):
    base, plain = _plain_ldp_row(wm_runs)
    dirs = sorted((wm_runs / "wall" / "tcwm-s0").glob("ldp-*"))
    args = planning.parser().parse_args([*base, "--ldp-proprio-readout", "metric"])
    r = planning.run_row("wall", "strict", "ldp-nogoal", "tcwm", 0, args)
    assert r["settings_id"] != plain["settings_id"] and "-pm-" in r["budget"] and "-pm-" not in plain["budget"]
    assert "proprio_readout=metric" in r["settings"] and "proprio_readout" not in plain["settings"]
    new = sorted(set((wm_runs / "wall" / "tcwm-s0").glob("ldp-*")) - set(dirs))
    assert len(new) == 1 and json.loads((new[0] / "ldp.json").read_text())["config"]["proprio_readout"] == "metric"


def test_a_resized_ldp_planner_is_its_own_planner_and_rows(results, wm_runs):
    base, plain = _plain_ldp_row(wm_runs)
    dirs = set((wm_runs / "wall" / "tcwm-s0").glob("ldp-*"))
    args = planning.parser().parse_args([*base, "--ldp-planner-hidden", "64", "--ldp-planner-depth", "2"])
    r = planning.run_row("wall", "strict", "ldp-nogoal", "tcwm", 0, args)
    assert r["settings_id"] != plain["settings_id"] and "-w64x2-" in r["budget"] and "-w" not in plain["budget"]
    assert "planner_size=64x2" in r["settings"] and "planner_size" not in plain["settings"]
    new = sorted(set((wm_runs / "wall" / "tcwm-s0").glob("ldp-*")) - dirs)
    cfg = json.loads((new[0] / "ldp.json").read_text())["config"]
    assert len(new) == 1 and (cfg["planner_hidden"], cfg["planner_depth"]) == (64, 2)


def test_ldp_data_trains_the_planner_on_the_named_dataset(results, wm_runs, tmp_path):
    from tcwm_gym.data.embed import embed_dataset
    from tcwm_gym.encoders import load_encoder
    from conftest import write_dot_dataset

    extra = write_dot_dataset(tmp_path / "more.h5", episodes=3, length=24, size=16, seed=1)
    embed_dataset(extra, load_encoder("random", dim=24, grid=2, input_size=16, seed=0), progress=False)
    base = [*TINY, "--cem-tasks", "--ldp-tasks", "wall", "--wm-runs", str(wm_runs), "--ldp-steps", "5",
            "--ldp-horizon", "3", "--ldp-execute", "2", "--ldp-diffusion-steps", "4", "--max-steps", "6"]
    own = planning.run_row("wall", "strict", "ldp-nogoal", "tcwm", 0, planning.parser().parse_args(base))
    args = planning.parser().parse_args([*base, "--ldp-data", f"wall={extra}", "pusht=elsewhere.h5"])
    r = planning.run_row("wall", "strict", "ldp-nogoal", "tcwm", 0, args)
    assert "demos=3" in r["settings"] and "demos=5" in own["settings"]  # the planner's own episode count
    assert r["settings_id"] != own["settings_id"] and "-more-" in r["budget"] and "-more-" not in own["budget"]
    assert "data=more.h5:3" in r["settings"] and "data=" not in own["settings"]
    # another dataset of the same size (e.g. perturbed demos) is another planner, row and label
    other = write_dot_dataset(tmp_path / "other.h5", episodes=3, length=24, size=16, seed=2)
    embed_dataset(other, load_encoder("random", dim=24, grid=2, input_size=16, seed=0), progress=False)
    r2 = planning.run_row("wall", "strict", "ldp-nogoal", "tcwm", 0,
                          planning.parser().parse_args([*base, "--ldp-data", f"wall={other}"]))
    assert r2["settings_id"] != r["settings_id"] and "-other-" in r2["budget"] and "data=other.h5:3" in r2["settings"]
    assert planning_ldp.ldp_data(args, "lift") is None  # other tasks keep the world model's own data
    with pytest.raises(SystemExit, match="TASK=PATH"):
        planning_ldp.ldp_data(planning.parser().parse_args(["--ldp-data", "lift"]), "lift")


def test_time_plans_alternates_both_models_in_one_process_and_gives_the_ratio(results, wm_runs):
    args = planning.parser().parse_args(["--time-plans", "--cem-tasks", "wall", "--seeds", "0", "--wm-runs",
                                         str(wm_runs), "--samples", "8", "--topk", "2", "--iterations", "1",
                                         "--horizon", "2", "--repeats", "3", "--quiet-wait", "0"])
    rows = {r["method"]: r for r in planning_timing.run_timing(args)}
    tc, dw = rows["tcwm"], rows["dinowm"]
    assert tc["load1_start"] == tc["load1"] and "loaded" in tc and tc["quiet_wait_s"] == 0.0
    assert tc["samples"] == dw["samples"] == 8 and tc["repeats"] == 3 and dw["ratio_to_dinowm"] == 1.0
    assert tc["ratio_to_dinowm"] == pytest.approx(tc["median_s"] / dw["median_s"])
    assert tc["q25_s"] <= tc["median_s"] <= tc["q75_s"] and tc["latent_dim"] < dw["latent_dim"]
    assert "ratio_to_dinowm" in (results / "planning_timing.md").read_text()
    assert planning_timing.run_timing(args)[0]["median_s"] == tc["median_s"]  # kept, not re-measured


def test_perturbed_rows_are_their_own_cells_and_pass_the_perturbation_through(results, wm_runs):
    args = planning.parser().parse_args([*TINY, "--wm-runs", str(wm_runs), "--perturb", "noise", "--cem-tasks",
                                         "wall", "--seeds", "0"])
    clean = planning.parser().parse_args(TINY)
    assert planning.settings_id(planning.requested(args, "strict", False)) != \
        planning.settings_id(planning.requested(clean, "strict", False))
    assert {c[2] for c in planning.cells(args)} == {"cem"}  # the baselines ignore frames: not re-run
    r = planning.run_row("wall", "strict", "cem", "tcwm", 0, args)
    assert r["perturb"] == "noise" and r["budget"].endswith("-noise")
    assert planning_tables.anchor("wall", "dinowm", "cem", "noise") == ("", "")


def test_a_proprio_weight_is_its_own_settings_and_reaches_the_planner(results, wm_runs):
    clean = planning.parser().parse_args([*TINY, "--wm-runs", str(wm_runs)])
    args = planning.parser().parse_args([*TINY, "--wm-runs", str(wm_runs), "--alpha-proprio", "1"])
    assert "alpha_proprio" not in planning.requested(clean, "strict", False)  # the protocol's default keeps its ids
    assert planning.settings_id(planning.requested(args, "strict", False)) != \
        planning.settings_id(planning.requested(clean, "strict", False))
    r = planning.run_row("wall", "strict", "cem", "tcwm", 0, args)
    assert "alpha_proprio=1.0" in r["settings"] and "-a1.0-" in r["budget"]
    assert "alpha_proprio=0.0" in planning.run_row("wall", "strict", "cem", "tcwm", 0, clean)["settings"]
    pos = planning.parser().parse_args([*TINY, "--wm-runs", str(wm_runs), "--alpha-proprio", "1",
                                        "--proprio-dims", "positions"])
    assert planning.settings_id(planning.requested(pos, "strict", False)) != \
        planning.settings_id(planning.requested(args, "strict", False))
    r = planning.run_row("wall", "strict", "cem", "tcwm", 0, pos)
    assert "proprio_dims=positions" in r["settings"] and "-a1.0-pos-" in r["budget"]


def test_waypoint_rows_are_their_own_cells_and_record_the_lookahead(results, wm_runs):
    args = planning.parser().parse_args([*TINY, "--wm-runs", str(wm_runs), "--waypoint", "--wp-lookahead", "1",
                                         "--protocol", "strict", "--methods", "tcwm"])
    assert ("wall", "strict", "waypoint", "tcwm", 0) in planning.cells(args)
    assert "waypoint" not in {c[2] for c in planning.cells(planning.parser().parse_args(TINY))}
    r = planning.run_row("wall", "strict", "waypoint", "tcwm", 0, args)
    assert r["planner"] == "waypoint" and "wp_lookahead=1" in r["settings"] and not r["sim_feedback"]
    other = planning.parser().parse_args([*TINY, "--wm-runs", str(wm_runs), "--waypoint", "--wp-lookahead", "2"])
    r2 = planning.run_row("wall", "strict", "waypoint", "tcwm", 0, other)  # another lookahead: not the kept row
    assert "wp_lookahead=2" in r2["settings"]
    ctg = planning.parser().parse_args([*TINY, "--wm-runs", str(wm_runs), "--waypoint", "--wp-cost", "graph",
                                        "--protocol", "strict", "--methods", "tcwm"])
    r3 = planning.run_row("wall", "strict", "waypoint", "tcwm", 0, ctg)  # the cost-to-go: its own planner and row
    assert r3["planner"] == "waypoint-ctg" and "wp_cost=graph" in r3["settings"] and "wp_lookahead" not in r3["settings"]
    assert planning.wp_name(planning.parser().parse_args([*TINY, "--wp-cost", "graph", "--wp-snap", "2"])) == \
        "waypoint-ctg-snap2"


def test_any_trained_variant_can_be_planned_through_and_gets_its_own_rows(results, wm_runs, tmp_path):
    runs = tmp_path / "runs"
    shutil.copytree(wm_runs / "wall" / "tcwm-s0", runs / "wall" / "tcwm_other-s0")
    shutil.copytree(wm_runs / "wall" / "tcwm-s0", runs / "wall" / "tcwm-s0")
    args = planning.parser().parse_args([*TINY, "--wm-runs", str(runs), "--protocol", "strict", "--cem-tasks", "wall",
                                         "--seeds", "0", "--methods", "tcwm_other", "--baselines", "random"])
    assert ("wall", "strict", "cem", "tcwm_other", 0) in planning.cells(args)
    r = planning.run_row("wall", "strict", "cem", "tcwm_other", 0, args)
    assert r["method"] == "tcwm_other" and any((runs / "wall" / "tcwm_other-s0").glob("plan-strict-cem-*"))
    base = planning.run_row("wall", "strict", "random", "none", 0, args)  # borrows the tcwm run's checkpoint
    assert base["method"] == "none" and base["episodes"] == 2
    with pytest.raises(FileNotFoundError, match="--variants missing_variant"):
        planning.run_row("wall", "strict", "cem", "missing_variant", 0, args)


def test_shipped_runs_link_the_package_checkpoint(tmp_path, monkeypatch, wm_runs):
    """`--wm-runs shipped` links the default checkpoint (never copies or writes into the package) and refuses
    what is not shipped."""
    src_dir = tmp_path / "ckpts"
    src_dir.mkdir()
    for ext in (".safetensors", ".json"):
        shutil.copy(wm_runs / "wall" / "tcwm-s0" / f"best{ext}", src_dir / f"wall{ext}")
    monkeypatch.setenv("TCWM_CHECKPOINT_DIR", str(src_dir))
    path = planning_models.shipped_run("wall", "tcwm", 0, root=tmp_path / "shipped")
    assert path == tmp_path / "shipped" / "wall" / "tcwm-s0" / "best.safetensors"
    assert path.is_symlink() and path.resolve() == (src_dir / "wall.safetensors").resolve()
    assert (path.parent / "best.json").resolve() == (src_dir / "wall.json").resolve()
    assert planning_models.shipped_run("wall", "tcwm", 0, root=tmp_path / "shipped") == path  # idempotent
    monkeypatch.setattr(planning_models, "SEED_CHECKPOINTS", tmp_path / "seeds")
    with pytest.raises(FileNotFoundError, match="tcwm train runs/defaults/wall/wall.h5 --method dinowm --seed 0 "
                                                "--steps 3000 --lr 0.002"):
        planning_models.shipped_run("wall", "dinowm", 0, root=tmp_path / "shipped")
    with pytest.raises(FileNotFoundError, match="build-default wall --seed 1 --work-dir runs/defaults-s1 --out"):
        planning_models.shipped_run("wall", "tcwm", 1, root=tmp_path / "shipped")
    (tmp_path / "seeds").mkdir()
    for ext in (".safetensors", ".json"):
        shutil.copy(src_dir / f"wall{ext}", tmp_path / "seeds" / f"wall-s1{ext}")
    rebuilt = tmp_path / "shipped" / "wall" / "tcwm-s1" / "best.safetensors"
    assert planning_models.shipped_run("wall", "tcwm", 1, root=tmp_path / "shipped") == rebuilt
    assert rebuilt.resolve() == (tmp_path / "seeds" / "wall-s1.safetensors").resolve()
    with pytest.raises(FileNotFoundError, match="build-default pusht"):
        planning_models.shipped_run("pusht", "tcwm", 0, root=tmp_path / "shipped")
    # a committed baseline (same data and budget, another method) is linked beside the shipped model
    for ext in (".safetensors", ".json"):
        shutil.copy(src_dir / f"wall{ext}", tmp_path / "seeds" / f"wall-dinowm-s0{ext}")
    baseline = planning_models.shipped_run("wall", "dinowm", 0, root=tmp_path / "shipped")
    assert baseline == tmp_path / "shipped" / "wall" / "dinowm-s0" / "best.safetensors"
    assert baseline.resolve() == (tmp_path / "seeds" / "wall-dinowm-s0.safetensors").resolve()


def test_a_changed_recipe_is_its_own_models_and_rows(tmp_path, monkeypatch, wm_runs):
    """`--wm-runs shipped:<recipe>` links benchmarks/checkpoints/<task>-<recipe>-s<k> and keys its rows apart."""
    monkeypatch.setattr(planning_models, "SEED_CHECKPOINTS", tmp_path / "seeds")
    with pytest.raises(FileNotFoundError, match="build-default wall --seed 0 --work-dir runs/defaults-random-s0"):
        planning_models.checkpoint("shipped:random", "wall", "tcwm", 0)
    (tmp_path / "seeds").mkdir()
    for ext in (".safetensors", ".json"):
        shutil.copy(wm_runs / "wall" / "tcwm-s0" / f"best{ext}", tmp_path / "seeds" / f"wall-random-s0{ext}")
    path = planning_models.recipe_run("wall", "tcwm", 0, "random", root=tmp_path / "shipped")
    assert path == tmp_path / "shipped-random" / "wall" / "tcwm-s0" / "best.safetensors"
    assert path.resolve() == (tmp_path / "seeds" / "wall-random-s0.safetensors").resolve()
    with pytest.raises(FileNotFoundError, match="runs/defaults-random/wall/wall.h5 --method dinowm"):
        planning_models.recipe_run("wall", "dinowm", 0, "random", root=tmp_path / "shipped")
    for ext in (".safetensors", ".json"):  # a baseline trained on that recipe's data sits beside its TC-WM
        shutil.copy(wm_runs / "wall" / "tcwm-s0" / f"best{ext}", tmp_path / "seeds" / f"wall-random-dinowm-s0{ext}")
    base = planning_models.recipe_run("wall", "dinowm", 0, "random", root=tmp_path / "shipped")
    assert base == tmp_path / "shipped-random" / "wall" / "dinowm-s0" / "best.safetensors" and base.exists()
    shipped = planning.parser().parse_args([*TINY, "--wm-runs", "shipped"])
    changed = planning.parser().parse_args([*TINY, "--wm-runs", "shipped:random"])
    want = planning.requested(changed, "strict", False)
    assert want["recipe"] == "random" and "recipe" not in planning.requested(shipped, "strict", False)
    assert planning.settings_id(want) != planning.settings_id(planning.requested(shipped, "strict", False))
    assert planning.budget_label(want).endswith("-mrandom")


def test_rerun_evaluates_a_kept_row_again_and_replaces_it(results, wm_runs):
    args = planning.parser().parse_args([*TINY, "--wm-runs", str(wm_runs), "--protocol", "strict",
                                         "--cem-tasks", "wall", "--methods", "tcwm", "--seeds", "0"])
    first = planning.run_row("wall", "strict", "random", "none", 0, args)
    key = f"wall-strict-random-none-s0-{first['settings_id']}"
    common.keep_row("planning", key, {**first, "successes": -1})  # a stale kept row
    assert planning.run_row("wall", "strict", "random", "none", 0, args)["successes"] == -1  # kept: not re-run
    rerun = planning.parser().parse_args([*TINY, "--wm-runs", str(wm_runs), "--protocol", "strict",
                                          "--cem-tasks", "wall", "--methods", "tcwm", "--seeds", "0", "--rerun"])
    again = planning.run_row("wall", "strict", "random", "none", 0, rerun)
    assert again["successes"] == first["successes"]  # evaluated again, and deterministic under its seeds
    assert common.kept_row("planning", key)["successes"] == first["successes"]


@pytest.mark.parametrize("flag, value, key, suffix", [("--substeps", "5", "substeps", "-ss5"),  # DINO-WM's maze
                                                      ("--contact", "dinowm", "contact", "-ctdinowm")])  # its wall
def test_simulator_options_are_rows_of_their_own_and_refused_for_model_planners(results, wm_runs, capsys,
                                                                                flag, value, key, suffix):
    clean = planning.parser().parse_args([*TINY, "--wm-runs", str(wm_runs)])
    other = planning.parser().parse_args([*TINY, "--wm-runs", str(wm_runs), flag, value])
    assert key not in planning.requested(clean, "dinowm", False)  # the default keeps its ids
    want = planning.requested(other, "dinowm", False)
    assert str(want[key]) == value and planning.settings_id(want) != \
        planning.settings_id(planning.requested(clean, "dinowm", False))
    assert planning.budget_label(want).endswith(suffix)
    with pytest.raises(SystemExit):  # the models' data ran the other simulator: only oracle / random rows
        planning.main([*TINY, "--wm-runs", str(wm_runs), flag, value, "--methods", "tcwm"])
    assert "only the oracle and random rows" in capsys.readouterr().err


@pytest.mark.parametrize("flag, key, suffix", [("--start-velocity", "start_velocity", "-svdinowm"),  # moving maze starts
                                               ("--sampler", "sampler", "-smdinowm")])  # DINO-WM's Wall sampler
def test_dinowm_samplers_are_rows_of_their_own(wm_runs, flag, key, suffix):
    clean = planning.parser().parse_args([*TINY, "--wm-runs", str(wm_runs)])
    other = planning.parser().parse_args([*TINY, "--wm-runs", str(wm_runs), flag, "dinowm"])
    assert key not in planning.requested(clean, "dinowm", False)  # the default keeps its ids
    want = planning.requested(other, "dinowm", False)
    assert want[key] == "dinowm"
    assert planning.settings_id(want) != planning.settings_id(planning.requested(clean, "dinowm", False))
    assert planning.budget_label(want).endswith(suffix)


def test_another_episode_seed_is_rows_of_their_own_on_fresh_episodes(results, wm_runs):
    clean = planning.parser().parse_args([*TINY, "--wm-runs", str(wm_runs)])
    fresh = planning.parser().parse_args([*TINY, "--wm-runs", str(wm_runs), "--episode-seed", "1000"])
    base, want = planning.requested(clean, "strict", False), planning.requested(fresh, "strict", False)
    assert base["seed"] == planning.EPISODE_SEED and want["seed"] == 1000
    assert planning.settings_id(want) != planning.settings_id(base)
    assert planning.budget_label(want).endswith("-es1000") and "-es" not in planning.budget_label(base)
    args = planning.parser().parse_args([*TINY, "--wm-runs", str(wm_runs), "--protocol", "strict", "--cem-tasks",
                                         "wall", "--methods", "tcwm", "--seeds", "0", "--episode-seed", "1000"])
    row = planning.run_row("wall", "strict", "random", "none", 0, args)
    assert "episode_seed=1000" in row["settings"]
    with planning.episode_rows(f"wall-strict-random-none-s0-{row['settings_id']}").open() as fh:
        assert [int(r["seed"]) for r in csv.DictReader(fh)] == list(range(1000, 1000 + row["episodes"]))


def test_a_goal_dataset_gives_rows_of_their_own_with_goals_from_its_episodes(results, wm_runs):
    """`--goal-dataset TASK=PATH`: dinowm goals from every episode of that file, as rows of their own."""
    from tcwm_gym.world_model.checkpoint import read_header

    data = read_header(wm_runs / "wall" / "tcwm-s0" / "best.safetensors")["train"]["dataset"]
    base = [*TINY, "--wm-runs", str(wm_runs), "--protocol", "dinowm", "--cem-tasks", "wall", "--methods",
            "--baselines", "random", "--seeds", "0"]
    plain = planning.parser().parse_args(base)
    other = planning.parser().parse_args([*base, "--goal-dataset", f"wall={data}"])
    assert "goal_dataset" not in planning.requested(plain, "dinowm", False, "wall")  # the default keeps its ids
    want = planning.requested(other, "dinowm", False, "wall")
    assert want["goal_dataset"] == "dots.h5:5" and planning.budget_label(want).endswith("-gddots")
    assert "goal_dataset" not in planning.requested(other, "dinowm", False, "pointmaze")  # named for wall only
    row = planning.run_row("wall", "dinowm", "random", "none", 0, other)
    assert row["budget"].endswith("-gddots") and row["settings_id"] == planning.settings_id(want)
    assert "goal_source=dataset" in row["settings"] and "goal_dataset=dots.h5:5" in row["settings"]
    assert planning.run_row("wall", "dinowm", "random", "none", 0, plain)["settings_id"] != row["settings_id"]
    with pytest.raises(SystemExit, match="TASK=PATH"):
        planning.goal_dataset(planning.parser().parse_args([*base, "--goal-dataset", "wall"]), "wall")
