"""tcwm plan: the goal-reaching protocol runs end to end and writes its outputs."""

from __future__ import annotations

import csv
import json
from typing import Any

import numpy as np
import pytest

from agents.plan_eval import PlanEvalConfig, run_plan_eval
from tcwm_gym.cli import main


def test_cem_protocol_writes_episodes_summary_and_strip(tmp_path, wall_checkpoint):
    ckpt, _ = wall_checkpoint
    cfg = PlanEvalConfig(checkpoint=str(ckpt), episodes=2, seed=99, max_steps=12, horizon=2, samples=16, topk=4,
                         iterations=2, execute=1, max_replans=4, out=str(tmp_path / "plan"), strip_episodes=1)
    s = run_plan_eval(cfg, progress=False)
    assert s["episodes"] == 2 and 0.0 <= s["success_rate"] <= 1.0 and s["time_per_plan_s"] > 0
    rows = list(csv.DictReader((tmp_path / "plan" / "episodes.csv").open()))
    assert [int(r["seed"]) for r in rows] == [99, 100]
    # An episode ends on success, the step limit or the replanning budget, whichever is first.
    for r in rows:
        assert int(r["plans"]) <= 4 and int(r["env_steps"]) <= 12
        assert r["success"] == "True" or int(r["plans"]) == 4 or int(r["env_steps"]) == 12
    assert json.loads((tmp_path / "plan" / "summary.json").read_text())["planner"] == "cem"
    assert (tmp_path / "plan" / "episodes.png").stat().st_size > 1000
    # Deterministic under the seed.
    again = run_plan_eval(PlanEvalConfig(**{**cfg.__dict__, "out": str(tmp_path / "again")}), progress=False)
    assert np.isclose(again["final_latent_distance"], s["final_latent_distance"])


def test_cli_plan_and_ldp_needs_a_planner(tmp_path, wall_checkpoint, capsys):
    ckpt, _ = wall_checkpoint
    assert main(["plan", str(ckpt), "--episodes", "1", "--max-steps", "4", "--horizon", "2", "--samples", "8",
                 "--topk", "2", "--iterations", "1", "--execute", "1", "--out", str(tmp_path / "p"),
                 "--no-progress"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["episodes"] == 1
    assert main(["plan", str(ckpt), "--planner", "ldp", "--episodes", "1", "--out", str(tmp_path / "q")]) == 2
    assert "--ldp" in capsys.readouterr().err


def test_cli_train_ldp_then_plan_with_ldp(tmp_path, wall_checkpoint, capsys):
    ckpt, ds = wall_checkpoint
    cache = ds.with_name("dots.random.emb.h5")
    assert main(["train-ldp", str(ckpt), str(ds), "--cache", str(cache), "--out", str(tmp_path / "ldp"),
                 "--steps", "20", "--batch-size", "16", "--horizon", "2", "--execute", "1", "--diffusion-steps", "5",
                 "--no-progress"]) == 0
    assert (tmp_path / "ldp" / "ldp.pt").exists()
    capsys.readouterr()
    assert main(["plan", str(ckpt), "--planner", "ldp", "--ldp", str(tmp_path / "ldp"), "--episodes", "1",
                 "--max-steps", "4", "--max-replans", "3", "--out", str(tmp_path / "q"), "--no-progress"]) == 0
    s = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert s["planner"] == "ldp" and s["episodes"] == 1


def test_random_baseline_runs_the_same_protocol(tmp_path, wall_checkpoint):
    ckpt, _ = wall_checkpoint
    cfg = PlanEvalConfig(checkpoint=str(ckpt), planner="random", episodes=2, seed=99, max_steps=12, execute=1,
                         max_replans=3, out=str(tmp_path / "rand"), strip_episodes=0)
    s = run_plan_eval(cfg, progress=False)
    rows = list(csv.DictReader((tmp_path / "rand" / "episodes.csv").open()))
    # execute=1 model step = frameskip env actions per "plan"; the replanning budget still applies.
    assert all(int(r["plans"]) <= 3 for r in rows) and s["planner"] == "random"
    again = run_plan_eval(PlanEvalConfig(**{**cfg.__dict__, "out": str(tmp_path / "again")}), progress=False)
    assert np.isclose(again["final_latent_distance"], s["final_latent_distance"])


def test_random_agent_respects_the_action_space():
    import gymnasium as gym

    from agents.common import RandomAgent

    agent = RandomAgent(gym.spaces.Box(-0.5, 2.0, (3,), np.float32), frameskip=2, execute=4, seed=1)
    a = agent.env_actions()
    assert a.shape == (8, 3) and a.dtype == np.float32 and a.min() >= -0.5 and a.max() <= 2.0
    agent.reset(seed=1)
    np.testing.assert_array_equal(agent.env_actions(), a)
    # Not the env's stream: a generator seeded like the env's np_random draws other numbers
    # (otherwise the agent would replay the goal sampler's random rollout).
    env_like = np.random.default_rng(1).uniform(-0.5, 2.0, size=(8, 3)).astype(np.float32)
    assert not np.allclose(a, env_like)


def test_cem_plans_through_the_env_and_can_use_the_history(tmp_path, wall_checkpoint, monkeypatch):
    from tcwm_gym.envs.planning_env import TCWMPlanningEnv

    ckpt, _ = wall_checkpoint
    shapes = []
    real = TCWMPlanningEnv.imagine

    def spy(self, z_hist, actions, a_hist=None, return_proprio=False):
        shapes.append(tuple(z_hist.shape[:2]))
        return real(self, z_hist, actions, a_hist=a_hist, return_proprio=return_proprio)

    monkeypatch.setattr(TCWMPlanningEnv, "imagine", spy)
    cfg = PlanEvalConfig(checkpoint=str(ckpt), episodes=1, seed=99, max_steps=12, horizon=2, samples=8, topk=2,
                         iterations=1, execute=1, max_replans=3, out=str(tmp_path / "h"), strip_episodes=0,
                         plan_history=True)
    run_plan_eval(cfg, progress=False)
    # The history grows from the reset frame up to num_hist frames, one model step apart.
    assert shapes and shapes[0] == (8, 1) and max(s[1] for s in shapes) > 1


def test_random_baseline_stream_depends_on_the_run_seed(tmp_path, wall_checkpoint):
    import gymnasium as gym

    from agents.common import RandomAgent

    space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    a0, a1 = RandomAgent(space, 2, seed=99, run_seed=0), RandomAgent(space, 2, seed=99, run_seed=1)
    assert not np.allclose(a0.env_actions(), a1.env_actions())  # same episode, another run: other actions
    ckpt, _ = wall_checkpoint
    base = dict(checkpoint=str(ckpt), planner="random", episodes=2, seed=99, max_steps=12, execute=1, max_replans=3,
                strip_episodes=0)

    def distances(**kw):
        s = run_plan_eval(PlanEvalConfig(**base, **kw, out=str(tmp_path / str(kw))), progress=False)
        rows = list(csv.DictReader((tmp_path / str(kw) / "episodes.csv").open()))
        return s["agent_seed"], [float(r["final_latent_distance"]) for r in rows]

    default, explicit, other = distances(), distances(agent_seed=0), distances(agent_seed=1)
    assert default == explicit and default[0] == 0  # default: the checkpoint's training seed
    assert other[0] == 1 and not np.allclose(other[1], default[1])


def test_summary_carries_a_wilson_interval(tmp_path, wall_checkpoint):
    from agents.common import wilson_interval

    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert wilson_interval(10, 10)[1] == 1.0 and wilson_interval(0, 0) == (0.0, 1.0)
    # exact at the ends for every n (the float formula gives 0.9999999999999999 at 100 / 100)
    assert all(wilson_interval(n, n)[1] == 1.0 and wilson_interval(0, n)[0] == 0.0 for n in range(1, 301))
    with pytest.raises(ValueError, match="0..n"):
        wilson_interval(3, 2)
    cfg = PlanEvalConfig(checkpoint=str(wall_checkpoint[0]), planner="random", episodes=3, max_steps=4,
                         out=str(tmp_path / "w"), strip_episodes=0)
    s = run_plan_eval(cfg, progress=False)
    assert s["success_ci95"] == list(wilson_interval(s["successes"], 3))
    assert json.loads((tmp_path / "w" / "summary.json").read_text())["success_ci95"] == s["success_ci95"]


def test_perturb_is_recorded_and_changes_what_the_planner_sees(tmp_path, wall_checkpoint, capsys):
    ckpt, _ = wall_checkpoint
    base = ["plan", str(ckpt), "--planner", "random", "--episodes", "2", "--max-steps", "6", "--execute", "1",
            "--strip-episodes", "0", "--no-progress"]
    assert main(base + ["--out", str(tmp_path / "clean")]) == 0
    assert main(base + ["--perturb", "noise"]) == 0  # default folder: plan-<protocol>-<planner>-<perturb>
    out = ckpt.parent / "plan-strict-random-noise"
    clean, noisy = (json.loads((d / "summary.json").read_text()) for d in (tmp_path / "clean", out))
    assert clean["perturb"] == "none" and noisy["perturb"] == "noise"
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    assert {r["perturb"] for r in rows} == {"noise"}
    # the same actions and simulator states (random planner, same seeds); only the observed latents differ
    assert noisy["env_steps_mean"] == clean["env_steps_mean"] and noisy["successes"] == clean["successes"]
    assert not np.isclose(noisy["final_latent_distance"], clean["final_latent_distance"])
    with pytest.raises(SystemExit):  # argparse names the choices
        main(base + ["--perturb", "blur"])
    assert "invalid choice: 'blur'" in capsys.readouterr().err


def test_a_killed_run_resumes_at_its_first_unfinished_episode(tmp_path, wall_checkpoint, monkeypatch):
    import agents.plan_eval as plan_eval

    ckpt, _ = wall_checkpoint
    base = dict(checkpoint=str(ckpt), episodes=3, seed=99, max_steps=8, horizon=2, samples=8, topk=2, iterations=1,
                execute=1, max_replans=3, strip_episodes=2)
    whole = run_plan_eval(PlanEvalConfig(**base, out=str(tmp_path / "whole")), progress=False)
    real, calls = plan_eval._episode, []

    def dies_on_the_third(*args, **kwargs):
        calls.append(args[4])
        if len(calls) == 3:
            raise KeyboardInterrupt  # as if killed during episode 2
        return real(*args, **kwargs)

    monkeypatch.setattr(plan_eval, "_episode", dies_on_the_third)
    out = tmp_path / "killed"
    with pytest.raises(KeyboardInterrupt):
        run_plan_eval(PlanEvalConfig(**base, out=str(out)), progress=False)
    assert (out / "episodes.partial.jsonl").is_file() and not (out / "episodes.csv").exists()
    with (out / "episodes.partial.jsonl").open("a") as fh:
        fh.write('{"seed": 101, "succ')  # a line cut short by the kill is dropped
    calls.clear()
    resumed = run_plan_eval(PlanEvalConfig(**base, out=str(out)), progress=False)
    assert calls == [101]  # only the unfinished episode ran again
    def rows(folder):  # every column but the plan time, which no two runs share
        return [{k: v for k, v in r.items() if k != "time_per_plan_s"}
                for r in csv.DictReader((folder / "episodes.csv").open())]

    assert rows(out) == rows(tmp_path / "whole") and len(rows(out)) == 3
    assert resumed["successes"] == whole["successes"]
    assert np.isclose(resumed["final_latent_distance"], whole["final_latent_distance"])
    assert (out / "episodes.png").stat().st_size > 1000  # both drawn episodes, one of them read back
    assert not (out / "episodes.partial.jsonl").exists() and not list(out.glob("strip_*.npz"))


def test_an_episode_log_kept_elsewhere_outlives_the_output_folder(tmp_path, wall_checkpoint, monkeypatch):
    """`episode_log=` keeps the rows outside `out`: the scratch folder can be lost and the run still resumes."""
    import shutil

    import agents.plan_eval as plan_eval

    ckpt, _ = wall_checkpoint
    kept = tmp_path / "results" / "row.partial.jsonl"
    base = dict(checkpoint=str(ckpt), planner="random", episodes=3, seed=99, max_steps=6, execute=1, max_replans=2,
                strip_episodes=0, episode_log=str(kept))
    real, calls = plan_eval._episode, []

    def dies_on_the_third(*args, **kwargs):
        calls.append(args[4])
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(plan_eval, "_episode", dies_on_the_third)
    with pytest.raises(KeyboardInterrupt):
        run_plan_eval(PlanEvalConfig(**base, out=str(tmp_path / "scratch")), progress=False)
    assert len(kept.read_text().splitlines()) == 3  # fingerprint + two finished episodes
    assert not (tmp_path / "scratch" / "episodes.partial.jsonl").exists()
    shutil.rmtree(tmp_path / "scratch")  # the scratch folder is lost
    calls.clear()
    s = run_plan_eval(PlanEvalConfig(**base, out=str(tmp_path / "elsewhere")), progress=False)
    assert calls == [101] and s["episodes"] == 3  # a new output folder: the log alone carries the run
    assert [int(r["seed"]) for r in csv.DictReader((tmp_path / "elsewhere" / "episodes.csv").open())] == [99, 100, 101]
    assert not kept.exists()  # cleared once episodes.csv is written


def test_a_run_with_other_settings_does_not_reuse_finished_episodes(tmp_path, wall_checkpoint):
    from agents.episode_log import EpisodeLog
    from agents.plan_eval import _fingerprint

    ckpt, _ = wall_checkpoint
    cfg = PlanEvalConfig(checkpoint=str(ckpt), planner="random", episodes=2, max_steps=4, execute=1, max_replans=2,
                         out=str(tmp_path / "r"), strip_episodes=0)
    other = PlanEvalConfig(**{**cfg.__dict__, "max_steps": 6})
    log = EpisodeLog(tmp_path / "r", _fingerprint(other))
    log.start([{"seed": 99, "success": True}])
    assert EpisodeLog(tmp_path / "r", _fingerprint(cfg)).load() == []  # other settings: start afresh
    assert log.load() == [{"seed": 99, "success": True}]
    s = run_plan_eval(cfg, progress=False)
    assert s["episodes"] == 2 and [int(r["seed"]) for r in csv.DictReader((tmp_path / "r" / "episodes.csv").open())] \
        == [99, 100]


def test_ldp_samples_are_for_the_ldp_planner_and_absent_from_the_default_fingerprint(tmp_path, wall_checkpoint):
    from agents.plan_eval import _fingerprint

    ckpt, _ = wall_checkpoint
    assert "ldp_samples" not in _fingerprint(PlanEvalConfig(checkpoint=str(ckpt), planner="ldp", ldp="d"))
    assert _fingerprint(PlanEvalConfig(checkpoint=str(ckpt), planner="ldp", ldp="d", ldp_samples=8))["ldp_samples"] == 8
    for planner, k in (("nn", 8), ("ldp", 0)):
        with pytest.raises(ValueError, match="--ldp-samples"):
            PlanEvalConfig(checkpoint=str(ckpt), planner=planner, ldp="d", ldp_samples=k)


def test_ldp_select_needs_several_ldp_samples_and_is_absent_from_the_default_fingerprint(tmp_path, wall_checkpoint):
    from agents.plan_eval import _fingerprint

    ckpt, _ = wall_checkpoint
    assert "ldp_select" not in _fingerprint(PlanEvalConfig(checkpoint=str(ckpt), planner="ldp", ldp="d", ldp_samples=8))
    picked = PlanEvalConfig(checkpoint=str(ckpt), planner="ldp", ldp="d", ldp_samples=8, ldp_select="model")
    assert _fingerprint(picked)["ldp_select"] == "model"
    for planner, k in (("ldp", None), ("ldp", 1), ("nn", None)):
        with pytest.raises(ValueError, match="--ldp-select"):
            PlanEvalConfig(checkpoint=str(ckpt), planner=planner, ldp="d", ldp_samples=k, ldp_select="model")


def test_a_rebuilt_checkpoint_at_the_same_path_does_not_reuse_episodes(tmp_path, wall_checkpoint):
    import shutil

    from agents.episode_log import EpisodeLog
    from agents.plan_eval import FINGERPRINT_ADDED, _fingerprint
    from tcwm_gym.world_model.checkpoint import read_checkpoint, save_checkpoint

    src, _ = wall_checkpoint
    ckpt = tmp_path / "m.safetensors"
    shutil.copyfile(src, ckpt)
    cfg = PlanEvalConfig(checkpoint=str(ckpt), planner="random", episodes=2, out=str(tmp_path / "r"))
    first = _fingerprint(cfg)
    EpisodeLog(tmp_path / "r", first).start([{"seed": 99, "success": True}])
    weights, head = read_checkpoint(ckpt)
    head.pop("format", None)
    save_checkpoint(ckpt, weights, {**head, "train": {**head["train"], "date": "another build"}})
    again = EpisodeLog(tmp_path / "r", _fingerprint(cfg), added=FINGERPRINT_ADDED)
    assert again.load() == []
    # A log written before the header hash existed is resumed (and its header upgraded on start).
    old = {k: v for k, v in first.items() if k != "checkpoint_header"}
    EpisodeLog(tmp_path / "o", old).start([{"seed": 99, "success": False}])
    resumed = EpisodeLog(tmp_path / "o", first, added=FINGERPRINT_ADDED)
    assert resumed.load() == [{"seed": 99, "success": False}]
    assert EpisodeLog(tmp_path / "o", {**first, "seed": 7}, added=FINGERPRINT_ADDED).load() == []
    # Options added later (the waypoint cost): a log without them is its run only at their defaults.
    older = {k: v for k, v in first.items() if k not in ("wp_cost", "wp_snap")}
    EpisodeLog(tmp_path / "w", older).start([{"seed": 99, "success": True}])
    assert EpisodeLog(tmp_path / "w", first, added=FINGERPRINT_ADDED).load() == [{"seed": 99, "success": True}]
    assert EpisodeLog(tmp_path / "w", {**first, "wp_cost": "graph"}, added=FINGERPRINT_ADDED).load() == []


def test_substeps_follow_the_models_data_and_others_are_for_the_simulator_planners(tmp_path, wall_checkpoint):
    from types import SimpleNamespace

    from agents.plan_eval import _fingerprint, _task_options

    ckpt, _ = wall_checkpoint
    with pytest.raises(ValueError, match="substeps"):
        PlanEvalConfig(checkpoint=str(ckpt), planner="oracle", substeps=0)
    maze = SimpleNamespace(task="pointmaze", task_options={})
    fast_maze = SimpleNamespace(task="pointmaze", task_options={"substeps": 5})

    def cfg(planner, substeps=None):
        return PlanEvalConfig(checkpoint=str(ckpt), planner=planner, substeps=substeps)

    assert _task_options(cfg("cem"), maze) == {} and _task_options(cfg("cem"), fast_maze) == {"substeps": 5}
    assert _task_options(cfg("oracle", 5), maze) == {"substeps": 5}  # the simulator alone may step faster
    assert _task_options(cfg("cem", 5), fast_maze) == {"substeps": 5}  # as its data: allowed
    with pytest.raises(ValueError, match="unlike the model's data"):
        _task_options(cfg("cem", 5), maze)
    # the default leaves the fingerprint as logs written before the option have it, so they still resume
    assert "substeps" not in _fingerprint(cfg("random"))
    assert _fingerprint(cfg("random", 5))["substeps"] == 5
    with pytest.raises(ValueError, match="PointMaze option"):  # the wall model's task has no substeps
        run_plan_eval(PlanEvalConfig(checkpoint=str(ckpt), planner="random", substeps=5, episodes=1,
                                     out=str(tmp_path / "r")), progress=False)


def test_wall_contact_follows_the_models_data_and_dinowm_is_for_the_simulator_planners(tmp_path, wall_checkpoint):
    from types import SimpleNamespace

    from agents.plan_eval import _fingerprint, _task_options

    ckpt, _ = wall_checkpoint
    wall = SimpleNamespace(task="wall", task_options={})

    def cfg(planner, contact=None):
        return PlanEvalConfig(checkpoint=str(ckpt), planner=planner, contact=contact)

    assert _task_options(cfg("cem"), wall) == {} and _task_options(cfg("cem", "slide"), wall) == {"contact": "slide"}
    assert _task_options(cfg("oracle", "dinowm"), wall) == {"contact": "dinowm"}
    with pytest.raises(ValueError, match="unlike the model's data"):
        _task_options(cfg("cem", "dinowm"), wall)
    with pytest.raises(ValueError, match="Wall option"):
        _task_options(cfg("oracle", "dinowm"), SimpleNamespace(task="pointmaze", task_options={}))
    assert "contact" not in _fingerprint(cfg("random")) and _fingerprint(cfg("random", "dinowm"))["contact"] == "dinowm"
    # End to end: the plan's env is built with the rule, and the run records it.
    from tcwm_gym.envs.planning_env import TCWMPlanningEnv
    from tcwm_gym.world_model import load_world_model

    wm = load_world_model(ckpt)
    env = TCWMPlanningEnv("wall", wm, **_task_options(cfg("oracle", "dinowm"), wm))
    assert env.task.contact == "dinowm" and "DINO-WM's contact rule" in env.task.spec.source
    env.close()
    s = run_plan_eval(PlanEvalConfig(checkpoint=str(ckpt), planner="random", contact="dinowm", episodes=1,
                                     out=str(tmp_path / "r"), strip_episodes=0), progress=False)
    assert s["config"]["contact"] == "dinowm" and s["episodes"] == 1


def _sampler_draws(cfg: PlanEvalConfig, task: str) -> tuple[Any, list[dict[str, Any]]]:
    """The reset options of episodes 99..148 under ``cfg``'s goal sampler for a model of ``task``."""
    from types import SimpleNamespace

    from agents.protocols import episode_options, resolve_protocol

    draw = episode_options(cfg, resolve_protocol(cfg, task, 5, 100), SimpleNamespace(task=task, header={}))
    return draw, [draw(seed) for seed in range(99, 149)]


def test_dinowm_sampler_draws_wall_starts_and_goals_with_its_clearance(tmp_path, wall_checkpoint, monkeypatch):
    from agents.plan_eval import _fingerprint
    from tcwm_gym.tasks.wall import DINOWM_MARGIN, WallTask

    ckpt, _ = wall_checkpoint
    cfg = PlanEvalConfig(checkpoint=str(ckpt), protocol="dinowm", sampler="dinowm")
    draw, opts = _sampler_draws(cfg, "wall")
    assert all(set(o) == {"start_state", "goal_state"} for o in opts)
    for o in opts:
        assert WallTask.room(o["start_state"]) != WallTask.room(o["goal_state"])
        assert abs(o["goal_state"][0] - 32.0) >= 3.5 + DINOWM_MARGIN
    np.testing.assert_array_equal(draw(99)["goal_state"], opts[0]["goal_state"])  # deterministic per seed
    assert len({tuple(o["start_state"]) for o in opts}) == 50
    assert "sampler" not in _fingerprint(PlanEvalConfig(checkpoint=str(ckpt)))  # old logs still resume
    assert _fingerprint(cfg)["sampler"] == "dinowm"
    with pytest.raises(ValueError, match="for Wall starts"):
        _sampler_draws(cfg, "pointmaze")
    with pytest.raises(ValueError, match="pass one of them"):
        _sampler_draws(PlanEvalConfig(checkpoint=str(ckpt), protocol="dinowm", sampler="dinowm",
                                      start_velocity="dinowm"), "wall")
    # end to end: the run resets its env with the sampler's start and goal, and the env starts there
    from tcwm_gym.envs.planning_env import TCWMPlanningEnv

    seen, real_reset = [], TCWMPlanningEnv.reset

    def reset(self, **kw):
        out = real_reset(self, **kw)
        seen.append((kw.get("options"), self.task.get_state().copy()))
        return out

    monkeypatch.setattr(TCWMPlanningEnv, "reset", reset)
    out = run_plan_eval(PlanEvalConfig(checkpoint=str(ckpt), planner="random", protocol="dinowm", sampler="dinowm",
                                       max_replans=1, episodes=1, out=str(tmp_path / "r")), progress=False)
    assert out["episodes"] == 1 and out["config"]["sampler"] == "dinowm"
    options, state = seen[-1]
    np.testing.assert_array_equal(options["goal_state"], opts[0]["goal_state"])
    np.testing.assert_allclose(state, opts[0]["start_state"])


def test_start_velocity_draws_dinowm_maze_starts_from_its_own_stream(tmp_path, wall_checkpoint):
    from agents.plan_eval import _fingerprint
    from agents.protocols import DINOWM_MAZE_VELOCITY

    ckpt, _ = wall_checkpoint
    moving = PlanEvalConfig(checkpoint=str(ckpt), protocol="dinowm", start_velocity="dinowm")
    draw, opts = _sampler_draws(moving, "pointmaze")
    v = np.stack([o["start_velocity"] for o in opts])
    assert v.shape == (50, 2) and np.all(np.abs(v) <= DINOWM_MAZE_VELOCITY)
    assert v.std() > 2.0  # spread over the bound, not at rest
    np.testing.assert_array_equal(draw(99)["start_velocity"], v[0])  # deterministic per episode seed
    assert _sampler_draws(PlanEvalConfig(checkpoint=str(ckpt), protocol="dinowm"), "pointmaze")[1][0] == {}
    assert "start_velocity" not in _fingerprint(PlanEvalConfig(checkpoint=str(ckpt)))  # old logs still resume
    assert _fingerprint(moving)["start_velocity"] == "dinowm"
    with pytest.raises(ValueError, match="PointMaze starts"):  # the wall checkpoint's task
        run_plan_eval(PlanEvalConfig(checkpoint=str(ckpt), planner="random", protocol="dinowm",
                                     start_velocity="dinowm", episodes=1, out=str(tmp_path / "r")), progress=False)
