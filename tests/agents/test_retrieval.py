"""agents.retrieval: the nearest-training-frame planner, on a tiny wall TC-WM + LDP, and `tcwm plan --planner nn`."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from conftest import build_ldp_with_heldout

from agents.ldp import LDPAgent, LDPConfig
from agents.ldp_tracking import load_demos
from agents.plan_eval import PlanEvalConfig, run_plan_eval
from agents.retrieval import RetrievalAgent, retrieval_index
from tcwm_gym.cli import main

CFG = LDPConfig(horizon=3, execute=2, diffusion_steps=4, planner_hidden=16, planner_depth=1, idm_hidden=16,
                idm_depth=1, steps=20, batch_size=16)


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    from tcwm_gym.world_model import load_world_model

    ckpt, path, ldp_dir, other = build_ldp_with_heldout(tmp_path_factory.mktemp("retrieval"), CFG)
    wm = load_world_model(ckpt)
    return ckpt, path, ldp_dir, other, wm, LDPAgent.load(ldp_dir, wm)


def test_a_training_frame_retrieves_its_own_future(setup):
    _, path, _, _, wm, ldp = setup
    agent = RetrievalAgent(ldp, retrieval_index(wm, ldp, path))
    own = load_demos(path, "wall", successful_only=False)
    z = wm.encode(own[0].rgb[:1], own[0].proprio[:1])
    fs = wm.frameskip
    want = ldp.features(wm.encode(own[0].rgb[fs:fs * (CFG.execute + 1):fs], own[0].proprio[fs:fs * (CFG.execute + 1):fs]))
    # The index is built from the float16 token cache, the query from live float32 tokens.
    np.testing.assert_allclose(agent.plan(z).numpy(), want.numpy(), rtol=0, atol=1e-2)
    assert agent.index.now_idx[agent.nearest(z)] == 0  # the first frame of the first indexed episode
    elsewhere = agent.plan(wm.encode(own[1].rgb[:1], own[1].proprio[:1])).numpy()
    assert np.abs(elsewhere - agent.plan(z).numpy()).max() > 0.1


def test_actions_are_bounded_split_into_env_steps_and_seeded(setup):
    _, path, _, other, wm, ldp = setup
    agent = RetrievalAgent(ldp, retrieval_index(wm, ldp, path))
    held = load_demos(other, "wall", successful_only=False)[0]
    z = wm.encode(held.rgb[:1], held.proprio[:1])
    agent.reset(seed=5)
    a = agent.env_actions(z, z_goal=None)
    assert a.shape == (CFG.execute * wm.frameskip, wm.action_dim) and a.dtype == np.float32
    assert np.abs(a).max() <= 1.0 and len(agent.plan_times) == 1
    agent.reset(seed=5)
    np.testing.assert_array_equal(agent.env_actions(z), a)
    assert agent.plan_times and len(agent.plan_times) == 1  # reset restarts the timings


def test_demo_mode_follows_one_demo_forward_within_its_window(setup):
    _, path, _, _, wm, ldp = setup
    index = retrieval_index(wm, ldp, path)
    agent = RetrievalAgent(ldp, index, mode="demo", window=3)
    demos = load_demos(path, "wall", successful_only=False)

    def z(demo, t):
        return wm.encode(demos[demo].rgb[t:t + 1], demos[demo].proprio[t:t + 1])

    for k in (2, 1):  # the demo whose first frame is the episode's first frame, whichever it is
        agent.reset(seed=0)
        assert agent.demo is None
        first = agent.nearest(z(k, 0))
        assert agent.demo == k and index.now_idx[first] == index.now_idx[agent._first[k]]
    # A frame far along the demo is out of a 3-frame window: each plan moves ahead 3 frames at most,
    # and a past frame never takes it back.
    a = agent.nearest(z(1, 20))
    b = agent.nearest(z(1, 20))
    assert first <= a <= first + 3 and a <= b <= a + 3 and agent.demo == 1
    assert agent.nearest(z(1, 0)) == b
    wide = RetrievalAgent(ldp, index, mode="demo", window=30)
    wide.nearest(z(1, 0))
    assert wide.nearest(z(1, 20)) == first + 20  # within reach, the frame itself
    # Frames of another demo do not switch demos within an episode.
    agent.nearest(z(3, 5))
    assert agent.demo == 1
    # The frame mode finds the same frame from anywhere.
    assert index.now_idx[RetrievalAgent(ldp, index).nearest(z(1, 20))] == index.now_idx[agent._first[1]] + 20


def test_actions_mode_chooses_the_demo_whose_first_actions_are_predicted(setup):
    from agents.retrieval import RIDGE_GRID

    _, path, _, _, wm, ldp = setup
    index = retrieval_index(wm, ldp, path)
    agent = RetrievalAgent(ldp, index, mode="actions", match_actions=7)
    r = agent.ridge
    # 7 env actions round down to whole model steps; the strength is one of the grid's.
    assert r["actions"] == 7 // wm.frameskip * wm.frameskip and r["lam"] in RIDGE_GRID
    assert r["targets"].shape == (5, r["actions"] * wm.action_dim)
    demos = load_demos(path, "wall", successful_only=False)
    np.testing.assert_allclose(r["targets"][2].numpy(), demos[2].actions[: r["actions"]].reshape(-1), atol=1e-6)
    chosen = []
    for k in range(5):
        agent.reset(seed=0)
        agent.nearest(wm.encode(demos[k].rgb[:1], demos[k].proprio[:1]))
        chosen.append(agent.demo)
    # The map is fitted on these demos: from its own first frame, each training demo chooses itself.
    assert chosen == [0, 1, 2, 3, 4]
    # Later plans follow the chosen demo forward, as in demo mode.
    assert agent.nearest(wm.encode(demos[4].rgb[3:4], demos[4].proprio[3:4])) >= agent._first[4]
    assert RetrievalAgent(ldp, index).ridge is None


def test_probe_mode_chooses_the_demo_whose_label_is_predicted(setup):
    from agents.retrieval import first_object_positions
    from tcwm_gym.tasks import make_task

    _, path, _, _, wm, ldp = setup
    index = retrieval_index(wm, ldp, path)
    demos = load_demos(path, "wall", successful_only=False)
    labels = np.stack([d.states[0][:2] for d in demos])  # the dot's start: a label per indexed demo
    agent = RetrievalAgent(ldp, index, mode="probe", labels=labels)
    assert agent.ridge["targets"].shape == (5, 2)
    chosen = []
    for d in demos:
        agent.reset(seed=0)
        agent.nearest(wm.encode(d.rgb[:1], d.proprio[:1]))
        chosen.append(agent.demo)
    assert chosen == [0, 1, 2, 3, 4]
    with pytest.raises(ValueError, match="one row per indexed demo"):
        RetrievalAgent(ldp, index, mode="probe", labels=labels[:3])
    with pytest.raises(ValueError, match="needs an object position"):
        first_object_positions(make_task("wall", image_size=16), path)


def test_replay_executes_the_retrieved_demos_recorded_actions(setup):
    _, path, _, _, wm, ldp = setup
    index = retrieval_index(wm, ldp, path)
    agent = RetrievalAgent(ldp, index, mode="demo", window=30, replay=True)
    demos = load_demos(path, "wall", successful_only=False)
    fs, steps = wm.frameskip, CFG.execute * wm.frameskip
    agent.reset(seed=0)
    first = agent.env_actions(wm.encode(demos[2].rgb[:1], demos[2].proprio[:1]))
    assert agent.demo == 2 and len(agent.plan_times) == 1
    np.testing.assert_allclose(first, demos[2].actions[:steps], atol=1e-6)  # the demo's own first actions
    later = agent.env_actions(wm.encode(demos[2].rgb[6:7], demos[2].proprio[6:7]))
    np.testing.assert_allclose(later, demos[2].actions[6:6 + steps], atol=1e-6)  # re-aligned to the frame seen
    # Near the demo's end fewer model steps were recorded: the last one is repeated.
    t = len(demos[2].rgb) - fs - 1  # the demo's last window: one model step ahead of its last frame
    assert index.now_idx[agent._last[2]] - index.now_idx[agent._first[2]] == t
    tail = agent.recorded(int(agent._last[2])).reshape(-1, wm.action_dim)
    last = demos[2].actions[t:t + fs]
    np.testing.assert_allclose(tail, np.tile(last, (CFG.execute, 1)), atol=1e-6)
    # Open loop: the demo's actions in order, whatever frame is seen, until its last window.
    loop = RetrievalAgent(ldp, index, mode="probe", labels=np.stack([d.states[0][:2] for d in demos]), replay=True,
                          open_loop=True)
    loop.reset(seed=0)
    loop.env_actions(wm.encode(demos[2].rgb[:1], demos[2].proprio[:1]))
    np.testing.assert_allclose(loop.env_actions(wm.encode(demos[4].rgb[9:10], demos[4].proprio[9:10])),
                               demos[2].actions[steps:2 * steps], atol=1e-6)
    for _ in range(len(demos[2].rgb)):
        loop.nearest(None)
    assert loop._match == agent._last[2] and loop.demo == 2
    frame = RetrievalAgent(ldp, index, open_loop=True)  # the frame lookup once, then that frame's demo
    frame.reset(seed=0)
    found = frame.nearest(wm.encode(demos[3].rgb[4:5], demos[3].proprio[4:5]))
    assert frame.nearest(None) == found + steps
    # Without replay the IDM decodes other actions than the recorded ones.
    idm = RetrievalAgent(ldp, index, mode="demo", window=30)
    idm.reset(seed=0)
    assert np.abs(idm.env_actions(wm.encode(demos[2].rgb[:1], demos[2].proprio[:1])) - first).max() > 1e-3


def test_refusals(setup):
    _, path, _, _, wm, ldp = setup
    index = retrieval_index(wm, ldp, path)
    empty = replace(index, now_idx=index.now_idx[:0], plan_idx=index.plan_idx[:0])
    with pytest.raises(ValueError, match="no planner window"):
        RetrievalAgent(ldp, empty)
    with pytest.raises(ValueError, match="unknown retrieval mode"):
        RetrievalAgent(ldp, index, mode="nearest")
    with pytest.raises(ValueError, match="must be >= 1"):
        RetrievalAgent(ldp, index, mode="demo", window=0)


def test_plan_eval_runs_the_nn_planner_from_the_checkpoints_own_data(setup, tmp_path, capsys):
    ckpt, path, ldp_dir, other, _, _ = setup
    cfg = PlanEvalConfig(checkpoint=str(ckpt), planner="nn", ldp=str(ldp_dir), episodes=2, max_steps=8,
                         max_replans=3, out=str(tmp_path / "nn"), strip_episodes=0)
    s = run_plan_eval(cfg, progress=False)
    assert s["planner"] == "nn" and s["episodes"] == 2 and s["time_per_plan_s"] > 0
    again = run_plan_eval(replace(cfg, out=str(tmp_path / "again")), progress=False)
    assert np.isclose(again["final_latent_distance"], s["final_latent_distance"])
    # Another dataset to retrieve from is another plan (and another run fingerprint).
    moved = run_plan_eval(replace(cfg, nn_data=str(other), nn_mode="demo", out=str(tmp_path / "other")),
                          progress=False)
    assert moved["config"]["nn_data"] == str(other) and moved["episodes"] == 2
    replayed = run_plan_eval(replace(cfg, nn_mode="demo", nn_replay=True, out=str(tmp_path / "replay")),
                             progress=False)
    assert replayed["config"]["nn_replay"] is True and replayed["episodes"] == 2
    assert main(["plan", str(ckpt), "--planner", "nn", "--episodes", "1", "--out", str(tmp_path / "q")]) == 2
    assert "--planner nn needs --ldp" in capsys.readouterr().err
    assert main(["plan", str(ckpt), "--planner", "nn", "--ldp", str(ldp_dir), "--episodes", "1", "--max-steps", "4",
                 "--max-replans", "2", "--out", str(tmp_path / "cli"), "--no-progress"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["planner"] == "nn"


def test_ridge_fit_recovers_a_linear_map_and_picks_its_strength_by_leave_one_out():
    import torch

    from agents.retrieval import ridge_fit

    g = torch.Generator().manual_seed(0)
    x = torch.randn(40, 6, generator=g)
    w, b = torch.randn(6, 3, generator=g), torch.randn(3, generator=g)
    fit = ridge_fit(x, x @ w + b, grid=(1e-6, 10.0, 1000.0))
    assert fit.lam == 1e-6 and fit.loo_mse < 1e-8  # noiseless data: the weakest strength wins
    new = torch.randn(5, 6, generator=g)
    np.testing.assert_allclose(fit.predict(new).numpy(), (new @ w + b).numpy(), atol=1e-3)
    # Pure noise: strong shrinkage predicts held-out rows better, and leave-one-out finds it.
    noise = ridge_fit(x, torch.randn(40, 3, generator=g), grid=(1e-6, 1000.0))
    assert noise.lam == 1000.0
