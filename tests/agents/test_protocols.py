"""The dinowm and strict protocols: settings, goal samplers and success tests on the real Wall env."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from agents.oracle import replay
from agents.plan_eval import PlanEvalConfig, _episode, run_plan_eval
from agents.protocols import DatasetSegments, SimulatorCheck, held_out_episodes, resolve_protocol
from tcwm_gym.cli import main
from tcwm_gym.data.collect import CollectConfig, collect
from tcwm_gym.data.dataset import OfflineDataset
from tcwm_gym.envs.planning_env import TCWMPlanningEnv
from tcwm_gym.tasks.registry import task_spec
from tcwm_gym.tasks.wall import WallTask


@pytest.fixture(scope="module")
def wall_data(tmp_path_factory):
    """A real Wall dataset (random policy, 16 px): 3 episodes of 20 steps."""
    out = tmp_path_factory.mktemp("walldata") / "wall.h5"
    return collect(CollectConfig(task="wall", episodes=3, max_steps=20, image_size=16, out=str(out), seed=0),
                   progress=False)


def _cfg(**kw) -> PlanEvalConfig:
    return PlanEvalConfig(**{"checkpoint": "unused.safetensors", **kw})


def test_strict_is_todays_protocol_and_has_no_simulator_feedback():
    st = resolve_protocol(_cfg(), "wall", 5, 50)
    assert (st.horizon, st.samples, st.topk, st.iterations, st.execute, st.max_replans) == (5, 300, 30, 10, 5, 50)
    assert st.goal_source == "random" and not st.sim_feedback and not st.success_at_plan_end
    assert st.max_steps == 50 and st.alpha_proprio == 0.0 and st.min_std == 0.05
    assert resolve_protocol(_cfg(max_steps=150, horizon=10), "wall", 5, 50).max_steps == 150
    with pytest.raises(ValueError, match="no simulator feedback"):
        resolve_protocol(_cfg(sim_feedback=True), "wall", 5, 50)
    with pytest.raises(ValueError, match="hard goals"):
        resolve_protocol(_cfg(goal_source="dataset"), "wall", 5, 50)


def test_dinowm_takes_dino_wm_settings_per_task_and_lists_deviations():
    wall = resolve_protocol(_cfg(protocol="dinowm"), "wall", 5, 50)
    assert (wall.horizon, wall.execute, wall.samples, wall.topk, wall.iterations) == (5, 5, 300, 30, 10)
    assert wall.goal_source == "random" and wall.alpha_proprio == 1.0 and wall.min_std == 0.0
    assert wall.sim_feedback and wall.success_at_plan_end and wall.deviations == ()
    assert wall.max_steps == 50 * 5 * 5  # the replanning cap binds, never the step limit
    pusht = resolve_protocol(_cfg(protocol="dinowm"), "pusht", 5, 100)
    assert (pusht.iterations, pusht.goal_source, pusht.alpha_proprio) == (30, "dataset", 1.0)
    maze = resolve_protocol(_cfg(protocol="dinowm"), "pointmaze", 5, 100)
    assert (maze.goal_source, maze.alpha_proprio) == ("random", 0.0)
    cpu = resolve_protocol(_cfg(protocol="dinowm", samples=100, iterations=4, sim_feedback=False), "wall", 5, 50)
    assert cpu.samples == 100 and not cpu.sim_feedback
    assert any("samples=100" in d for d in cpu.deviations) and any("simulator" in d for d in cpu.deviations)


def test_success_tests_are_dino_wm_thresholds():
    from tcwm_gym.tasks.pusht import SUCCESS_ANGLE

    assert task_spec("wall").success_threshold == 4.5 and task_spec("pointmaze").success_threshold == 0.5
    assert task_spec("pusht").success_threshold == 20 and SUCCESS_ANGLE == pytest.approx(math.pi / 9)
    assert task_spec("reacher").success_threshold == 0.15
    task = WallTask(image_size=16)
    task.reset(seed=0)
    goal = np.array([20.0, 40.0, 0.0, 0.0])
    for dx, ok in ((4.4, True), (4.6, False)):
        task.set_state(goal + [dx, 0, 0, 0])
        assert task.is_success(goal) is ok


def test_dataset_segments_are_reachable_in_goal_h_model_steps(wall_data):
    fs, goal_h = 2, 3
    seg = DatasetSegments(wall_data, None, fs * goal_h + 1, "wall")
    with OfflineDataset(wall_data) as ds:
        eps = [ds.episode(i, keys=("states", "actions")) for i in range(len(ds))]
    task = WallTask(image_size=16)
    task.reset(seed=0)
    for seed in (99, 100, 101):
        opt = seg.options(seed)
        np.testing.assert_array_equal(opt["start_state"], seg.options(seed)["start_state"])  # seeded
        ep, t = next((e, t) for e in eps for t in range(len(e["states"]))
                     if np.array_equal(e["states"][t], opt["start_state"]))
        np.testing.assert_array_equal(opt["goal_state"], ep["states"][t + fs * goal_h])
        task.set_state(opt["start_state"])
        replay(task, ep["actions"][t:t + fs * goal_h])  # the recorded actions reach the goal
        np.testing.assert_allclose(task.get_state(), opt["goal_state"], atol=1e-9)
    with pytest.raises(ValueError, match="lower --goal-h"):
        DatasetSegments(wall_data, None, 50, "wall")
    with pytest.raises(ValueError, match="holds task"):
        DatasetSegments(wall_data, None, 5, "pointmaze")
    with pytest.raises(FileNotFoundError, match="--goal-source random"):
        DatasetSegments(wall_data.with_name("missing.h5"), None, 5, "wall")


def test_held_out_episodes_are_the_checkpoints_validation_split(wall_data, tmp_path):
    header = {"train": {"dataset": str(wall_data), "val_episodes": [2]}}
    assert held_out_episodes(header, None) == (str(wall_data), [2])
    assert held_out_episodes(header, str(wall_data)) == (str(wall_data), [2])
    other = tmp_path / "other.h5"
    other.write_bytes(b"")
    assert held_out_episodes(header, str(other)) == (str(other), None)  # never trained on: all episodes
    with pytest.raises(ValueError, match="--dataset"):
        held_out_episodes({"train": {}}, None)


def test_simulator_check_replays_the_plan_and_restores_the_state(wall_checkpoint):
    env = TCWMPlanningEnv("wall", wall_checkpoint[0])
    start, goal = np.array([10.0, 40.0, 0.0, 0.0]), np.array([16.0, 40.0, 0.0, 0.0])
    env.reset(seed=0, options={"start_state": start, "goal_state": goal})
    check = SimulatorCheck(env, frameskip=2)
    right = np.tile([1.0, 0.0], (2, 2)).astype(np.float32)  # 2 model steps = 4 env steps of +2 in x
    assert check(right) is True  # ends at x = 18, 2 from the goal
    assert check(np.zeros_like(right)) is False  # stays at x = 10, 6 from the goal
    np.testing.assert_allclose(env.task.get_state(), start)
    assert check.calls == 2


def test_success_is_tested_at_plan_end_in_dinowm_and_at_every_step_in_strict(wall_checkpoint):
    class Right:
        """Runs 8 env steps of +x per plan: through the goal (x = 14..18) and past it (x = 26)."""

        def reset(self, seed=None):
            pass

        def env_actions(self, *_, **__):
            return np.tile([1.0, 0.0], (8, 1)).astype(np.float32)

    opts = {"start_state": np.array([10.0, 40.0, 0.0, 0.0]), "goal_state": np.array([18.0, 40.0, 0.0, 0.0])}
    rows = {}
    for protocol in ("strict", "dinowm"):
        cfg = _cfg(planner="random", protocol=protocol, max_replans=3)
        st = resolve_protocol(cfg, "wall", 2, 50)
        env = TCWMPlanningEnv("wall", wall_checkpoint[0], max_episode_steps=st.max_steps)
        rows[protocol] = _episode(env, Right(), cfg, st, 0, opts, 0, keep_frames=False)
    assert rows["strict"]["success"] and rows["strict"]["env_steps"] == 2  # x = 14: 4 < 4.5
    assert not rows["dinowm"]["success"] and rows["dinowm"]["plans"] == 3  # every plan ends off the goal


def test_dinowm_oracle_reaches_dataset_goals_with_labelled_feedback(tmp_path, wall_checkpoint, wall_data):
    cfg = PlanEvalConfig(checkpoint=str(wall_checkpoint[0]), planner="oracle", protocol="dinowm",
                         goal_source="dataset", dataset=str(wall_data), goal_h=9, samples=32, topk=4, iterations=3,
                         episodes=3, max_replans=10, out=str(tmp_path / "o"), strip_episodes=0)
    s = run_plan_eval(cfg, progress=False)
    assert s["success_at_start"] == 0  # these segments' goals are 4.8 to 11.8 away from their starts
    assert s["success_rate"] == 1.0 and s["successes"] == 3 and s["protocol"] == "dinowm" and s["sim_feedback"]
    lo, hi = s["success_ci95"]
    assert 0.4 < lo < 1.0 and hi == 1.0  # Wilson interval of 3 / 3
    assert any("samples=32" in d for d in s["deviations"])
    rows = list(csv.DictReader((tmp_path / "o" / "episodes.csv").open()))
    assert all(r["sim_feedback"] == "True" and r["protocol"] == "dinowm" for r in rows)


def test_dinowm_cem_counts_its_simulator_checks(tmp_path, wall_checkpoint, wall_data):
    base = dict(checkpoint=str(wall_checkpoint[0]), protocol="dinowm", goal_source="dataset", dataset=str(wall_data),
                goal_h=2, samples=8, topk=2, iterations=2, episodes=2, max_replans=2, strip_episodes=0)
    on = run_plan_eval(PlanEvalConfig(**base, out=str(tmp_path / "on")), progress=False)
    off = run_plan_eval(PlanEvalConfig(**base, sim_feedback=False, out=str(tmp_path / "off")), progress=False)
    assert on["sim_feedback"] and on["sim_checks_mean"] > 0
    assert not off["sim_feedback"] and off["sim_checks_mean"] == 0 and any("simulator" in d for d in off["deviations"])


def test_cli_runs_both_protocols(tmp_path, wall_checkpoint, wall_data, capsys):
    ckpt = str(wall_checkpoint[0])
    small = ["--episodes", "1", "--samples", "8", "--topk", "2", "--iterations", "1", "--max-replans", "2",
             "--no-progress", "--strip-episodes", "0"]
    assert main(["plan", ckpt, "--protocol", "dinowm", "--goal-source", "dataset", "--dataset", str(wall_data),
                 "--goal-h", "2", "--out", str(tmp_path / "d"), *small]) == 0
    s = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert s["protocol"] == "dinowm" and s["goal_source"] == "dataset" and len(s["success_ci95"]) == 2
    assert main(["plan", ckpt, "--protocol", "strict", "--horizon", "2", "--execute", "1", "--max-steps", "4",
                 "--planner", "oracle", "--out", str(tmp_path / "s"), *small]) == 0
    s = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert s["protocol"] == "strict" and s["planner"] == "oracle" and not s["sim_feedback"]
    assert main(["plan", ckpt, "--sim-feedback", "--out", str(tmp_path / "x"), *small]) == 2
    assert "--protocol dinowm" in capsys.readouterr().err
