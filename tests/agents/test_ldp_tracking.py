"""agents.ldp_tracking and benchmarks.ldp_tracking on real Wall episodes with a tiny TC-WM + LDP."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import TINY_MODEL

from agents.ldp import LDPAgent, LDPConfig, train_ldp
from agents.ldp_tracking import load_demos, track_demo
from benchmarks import common, ldp_tracking
from tcwm_gym.tasks import make_task

CFG = LDPConfig(horizon=3, execute=2, diffusion_steps=4, planner_hidden=16, planner_depth=1, idm_hidden=16,
                idm_depth=1, steps=20, batch_size=16)


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    """A tiny TC-WM and LDP trained on 4 real Wall episodes, and 3 Wall episodes of another seed."""
    from tcwm_gym.data.collect import CollectConfig, collect
    from tcwm_gym.data.embed import embed_dataset
    from tcwm_gym.encoders import load_encoder
    from tcwm_gym.world_model import load_world_model
    from tcwm_gym.world_model.train import TrainConfig, train

    root = tmp_path_factory.mktemp("ldp_tracking")
    enc = load_encoder("random", dim=24, grid=2, input_size=16, seed=0)
    paths, caches = {}, {}
    for name, seed, n in (("train", 0, 4), ("heldout", 1, 3)):
        paths[name] = collect(CollectConfig(task="wall", episodes=n, max_steps=40, out=str(root / f"{name}.h5"),
                                            image_size=16, seed=seed), progress=False)
        caches[name] = embed_dataset(paths[name], enc, progress=False)
    train(TrainConfig(dataset=str(paths["train"]), cache=str(caches["train"]), out=str(root / "run"), steps=4,
                      batch_size=8, val_batches=1, vis_steps=0), TINY_MODEL, progress=False)
    ckpt = root / "run" / "best.safetensors"
    wm = load_world_model(ckpt)
    train_ldp(load_world_model(ckpt, load_encoder=False), paths["train"], caches["train"], CFG, root / "ldp",
              progress=False)
    return root, ckpt, wm, paths["heldout"]


def test_replay_reproduces_each_demo_exactly(setup):
    root, _, wm, held = setup
    agent, task = LDPAgent.load(root / "ldp", wm), make_task("wall", image_size=16)
    demos = load_demos(held, "wall", successful_only=False)
    assert len(demos) == 3 and [d.index for d in demos] == [0, 1, 2]
    for d in demos:
        r = track_demo(task, wm, agent, d, "replay")
        # The demo's last state is the goal: a faithful replay ends on it (or succeeds before it).
        assert r["success"] and r["env_steps"] <= r["demo_steps"] == len(d.actions)
        if r["env_steps"] == r["demo_steps"]:
            assert r["final_state_error"] < 1e-9


def test_idm_and_ldp_controllers_are_seeded_and_budgeted(setup):
    root, _, wm, held = setup
    agent, task = LDPAgent.load(root / "ldp", wm), make_task("wall", image_size=16)
    demo = next(d for d in load_demos(held, "wall", successful_only=False)
                if not track_demo(task, wm, agent, d, "idm")["success_at_start"])
    for controller in ("idm", "ldp"):
        a = track_demo(task, wm, agent, demo, controller, seed=3, margin=0.5)
        assert a == track_demo(task, wm, agent, demo, controller, seed=3, margin=0.5)
        assert a["controller"] == controller and 0 < a["env_steps"] <= round(1.5 * len(demo.actions))
        assert a["success"] or a["env_steps"] == round(1.5 * len(demo.actions))
    # The IDM's oracle plan differs from the planner's own: not the same actions, so not the same end.
    idm, ldp = (track_demo(task, wm, agent, demo, c, seed=3) for c in ("idm", "ldp"))
    assert idm["final_state_error"] != ldp["final_state_error"] or idm["env_steps"] != ldp["env_steps"]


def test_refusals(setup):
    root, _, wm, held = setup
    agent, task = LDPAgent.load(root / "ldp", wm), make_task("wall", image_size=16)
    demo = load_demos(held, "wall", episodes=1, successful_only=False)[0]
    with pytest.raises(ValueError, match="unknown controller"):
        track_demo(task, wm, agent, demo, "teleport")
    with pytest.raises(ValueError, match="not the planner's 'pointmaze'"):
        load_demos(held, "pointmaze")


def test_benchmark_keeps_rows_resumes_and_tables(setup, tmp_path, monkeypatch):
    root, ckpt, _, held = setup
    monkeypatch.setattr(common, "RESULTS", tmp_path / "results")
    rows = ldp_tracking.run(root / "ldp", ckpt, held, ["replay", "idm"], episodes=2, successful_only=False,
                             progress=False)
    assert [r["controller"] for r in rows] == ["replay", "idm"] and all(r["episodes"] == 2 for r in rows)
    assert rows[0]["successes"] == 2 and rows[0]["ci95_low"] < 1.0 == rows[0]["ci95_high"]
    part = next((common.RESULTS / "ldp_tracking_runs").glob("*-idm-*.partial.jsonl"))
    eps = [json.loads(line) for line in part.read_text().splitlines()]
    assert len(eps) == 2 and {e["controller"] for e in eps} == {"idm"}
    # A kept row is reused; a lost row is rebuilt from its partial episodes without rerunning them.
    (common.RESULTS / "ldp_tracking_runs" / f"{part.name[:-len('.partial.jsonl')]}.json").unlink()
    part.write_text("\n".join(json.dumps(dict(e, env_steps=999)) for e in eps) + "\n")
    again = ldp_tracking.run(root / "ldp", ckpt, held, ["replay", "idm"], episodes=2, successful_only=False,
                             progress=False)
    assert again[0] == rows[0] and again[1]["env_steps_mean"] == 999
    ldp_tracking.write_tables()
    md = (common.RESULTS / "ldp_tracking.md").read_text()
    assert md.count("| wall |") == 2 and np.isclose(rows[0]["success_rate"], 1.0)
    with pytest.raises(SystemExit, match="does not exist"):
        ldp_tracking.main(["--planner", str(tmp_path / "none"), "--checkpoint", str(ckpt), "--data", str(held)])


def test_nn_tracks_the_retrieved_future_seeded_and_needs_its_index(setup):
    from agents.retrieval import RetrievalAgent, retrieval_index

    root, ckpt, wm, held = setup
    agent = LDPAgent.load(root / "ldp", wm)
    retriever = RetrievalAgent(agent, retrieval_index(wm, agent, root / "train.h5"))
    task = make_task("wall", image_size=16)
    demo = load_demos(held, "wall", episodes=1, successful_only=False)[0]
    r = track_demo(task, wm, agent, demo, "nn", seed=1, retriever=retriever)
    assert r == track_demo(task, wm, agent, demo, "nn", seed=1, retriever=retriever) and r["controller"] == "nn"
    with pytest.raises(ValueError, match="needs retriever="):
        track_demo(task, wm, agent, demo, "nn")
    with pytest.raises(ValueError, match="--index-data"):
        ldp_tracking.run(root / "ldp", ckpt, held, ["nn"], episodes=1, successful_only=False, progress=False)
    with pytest.raises(ValueError, match="shares 3 episode seeds"):
        ldp_tracking.run(root / "ldp", ckpt, held, ["nn"], episodes=1, successful_only=False, index_data=held,
                         progress=False)


def test_a_source_demo_is_followed_from_another_demos_start(setup):
    root, _, wm, held = setup
    agent, task = LDPAgent.load(root / "ldp", wm), make_task("wall", image_size=16)
    demos = load_demos(held, "wall", successful_only=False)
    own = track_demo(task, wm, agent, demos[0], "replay")
    assert track_demo(task, wm, agent, demos[0], "replay", source=demos[0]) == dict(own, source_episode=0)
    # The other demo's actions from this demo's start: another trajectory, budgeted by the longer demo.
    other = track_demo(task, wm, agent, demos[0], "replay", source=demos[1])
    assert other["source_episode"] == 1 and other["demo_seed"] == demos[0].seed
    assert other["env_steps"] <= max(len(demos[0].actions), len(demos[1].actions))
    assert other["final_state_error"] != own["final_state_error"]
    idm = track_demo(task, wm, agent, demos[0], "idm", seed=3, source=demos[1])
    assert idm == track_demo(task, wm, agent, demos[0], "idm", seed=3, source=demos[1])


def test_best_controllers_follow_the_index_demo_whose_start_label_is_nearest(setup, tmp_path, monkeypatch):
    from agents.ldp_tracking import start_label

    root, ckpt, _, held = setup
    monkeypatch.setattr(common, "RESULTS", tmp_path / "results")
    task = make_task("wall", image_size=16)
    dot = lambda task, seed, state: np.asarray(state[:2])  # noqa: E731  (Wall's state starts with the dot's x, y)
    demos = load_demos(held, "wall", successful_only=False)
    train = load_demos(root / "train.h5", "wall", successful_only=False)
    sources = ldp_tracking.best_sources(task, demos, root / "train.h5", successful_only=False, label=dot)
    for d in demos:
        want = min(train, key=lambda t: float(np.sum((t.states[0][:2] - d.states[0][:2]) ** 2)))
        assert sources[d.index].index == want.index
    rows = ldp_tracking.run(root / "ldp", ckpt, held, ["best-replay"], episodes=2, successful_only=False,
                             index_data=root / "train.h5", progress=False, label=dot)
    assert rows[0]["controller"] == "best-replay" and rows[0]["index_data"] == "train.h5"
    part = next((common.RESULTS / "ldp_tracking_runs").glob("*-best-replay-train-*.partial.jsonl"))
    eps = [json.loads(line) for line in part.read_text().splitlines()]
    assert [e["source_episode"] for e in eps] == [sources[d.index].index for d in demos[:2]]
    assert {e["controller"] for e in eps} == {"replay"}
    rel = ldp_tracking.run(root / "ldp", ckpt, held, ["best-replay"], episodes=2, successful_only=False,
                           index_data=root / "train.h5", progress=False, label=dot, start="relative")
    assert rel[0]["controller"] == "best-replay-rel"  # its own row beside the object-position one
    with pytest.raises(ValueError, match="--index-data"):
        ldp_tracking.run(root / "ldp", ckpt, held, ["best-idm"], episodes=1, successful_only=False, progress=False)
    with pytest.raises(ValueError, match="needs an object position"):
        start_label(task, 0, demos[0].states[0])


def test_a_relative_start_label_is_the_objects_offset_from_the_gripper():
    from agents.ldp_tracking import start_label

    task = make_task("lift", image_size=16)
    try:
        task.reset(seed=4)
        state = task.get_state()
        world = start_label(task, 4, state)
        rel = start_label(task, 4, state, "relative")
        np.testing.assert_allclose(rel, world - np.asarray(task.eef_pos()), atol=1e-9)
        assert world.shape == (3,) and np.linalg.norm(rel) > 0.01  # the gripper starts above, not at, the cube
        with pytest.raises(ValueError, match="unknown start label"):
            start_label(task, 4, state, "polar")
    finally:
        task.close()
