"""Waypoints among the dataset's latents: the graph, its paths, the subgoal, and `tcwm plan`."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from agents.plan_eval import PlanEvalConfig, run_plan_eval
from agents.waypoints import LatentGraph, WaypointAgent, WaypointConfig


def _corner_graph(lookahead: int = 4) -> tuple[LatentGraph, np.ndarray]:
    """Episode 0 runs along y = 0 from x = 0 to 9, episode 1 up x = 9 from y = 0 to 9, episode 2
    along y = 3 from x = -3 to 6 (a corridor 3 away from the first: farther than one step, so never
    joined to it, and ending short of the second)."""
    a = np.stack([np.arange(10.0), np.zeros(10)], 1)
    b = np.stack([np.full(10, 9.0), np.arange(10.0)], 1)
    c = np.stack([np.arange(10.0) - 3, np.full(10, 3.0)], 1)
    pts = np.concatenate([a, b, c]).astype(np.float32)
    ep = np.repeat([0, 1, 2], 10)
    graph = LatentGraph(torch.as_tensor(pts)[:, None], ep, WaypointConfig(lookahead=lookahead, knn=3),
                        proprio=pts * 10)
    return graph, pts


def test_paths_follow_recorded_transitions_and_same_place_matches():
    graph, _ = _corner_graph()
    # One step along an episode has distance (1^2 + 0) / 2 = 0.5, the median: the radius.
    assert graph.radius == pytest.approx(0.5)
    path = graph.path(0, 19)  # start of episode 0 -> end of episode 1, through the corner
    assert path[:9] == list(range(9)) and path[-1] == 19 and len(path) - 1 == 18
    lat = graph.latents[:, 0]
    assert all((lat[i] - lat[j]).pow(2).mean() <= graph.radius for i, j in zip(path, path[1:]))
    # The corridor 3 away is never joined to the others, so there is no path to it.
    assert graph.path(0, 25) == [0]


def test_nearest_and_subgoal_lookahead():
    graph, pts = _corner_graph(lookahead=4)
    z = lambda xy: torch.tensor([[xy]], dtype=torch.float32)  # noqa: E731
    assert graph.nearest(z([2.1, 0.2])) == 2
    target, info = graph.subgoal(z([0.0, 0.0]), z([9.0, 9.0]))
    assert info == {"hops": 18, "waypoint": 4} and torch.allclose(target[0, 0], torch.tensor(pts[4]))
    # Within `lookahead` hops of the goal node (or not connected to it): the goal itself.
    goal = z([9.0, 8.0])
    target, info = graph.subgoal(z([9.0, 5.0]), goal)
    assert info["waypoint"] is None and torch.equal(target, goal)
    target, info = graph.subgoal(z([0.0, 0.0]), z([5.0, 3.0]))
    assert info["waypoint"] is None and info["hops"] == 0


class _RecordingCEM:
    """Stands in for CEMAgent to see what the waypoint agent asks it to plan toward."""

    class config:  # noqa: N801
        alpha_proprio = 0.0

    def __init__(self) -> None:
        self.calls: list[tuple[torch.Tensor, object]] = []
        self.exhausted = False

    def reset(self, seed=None) -> None:
        self.calls.clear()

    def env_actions(self, z_now, target, goal_proprio=None, a_hist=None, stop=None):
        self.calls.append((target, goal_proprio))
        return np.zeros((2, 2), np.float32)


def test_agent_hands_cem_the_waypoint_latent_and_its_recorded_proprio():
    graph, pts = _corner_graph(lookahead=4)
    cem = _RecordingCEM()
    agent = WaypointAgent(cem, graph)
    agent.reset(seed=0)
    goal = torch.tensor([[[9.0, 9.0]]])
    agent.env_actions(torch.tensor([[[0.0, 0.0]]]), goal, goal_proprio=np.ones(2))
    target, prop = cem.calls[-1]
    assert torch.allclose(target[0, 0], torch.tensor(pts[4])) and np.allclose(prop, pts[4] * 10)
    agent.env_actions(torch.tensor([[[9.0, 7.0]]]), goal, goal_proprio=np.ones(2))
    target, prop = cem.calls[-1]
    assert torch.equal(target, goal) and np.allclose(prop, 1.0)  # the real goal keeps its own proprio


def test_cost_to_go_is_the_path_length_along_the_graph_not_the_straight_line():
    graph, pts = _corner_graph()
    step = 1 / np.sqrt(2)  # one recorded step of (1, 0): its latent RMS distance over 2 entries
    z = lambda *xy: torch.tensor([[list(p)] for p in xy], dtype=torch.float32)  # noqa: E731
    cost = graph.cost_to_go(torch.tensor([[9.0, 9.0]]))
    # On the graph: the path length from the node to the goal node; at the goal: 0. (Episode 0's (8, 0)
    # is a same-place match of episode 1's (9, 0), so (x, 0) is 18 - x steps from (9, 9).)
    on_path = cost(z(*pts[:9]))
    assert np.allclose(on_path.numpy(), [(18.0 - x) * step for x in range(9)], atol=1e-5)
    assert cost(z((9.0, 9.0))).item() == pytest.approx(0.0, abs=1e-6)
    assert cost(z((9.0, 8.0))).item() == pytest.approx(step, rel=1e-5)
    # Half a step off the L beside (4, 0): the cheapest of its nearest nodes, here (5, 0), its path length
    # plus the state's RMS distance to it.
    assert cost(z((4.0, 0.5))).item() == pytest.approx((13.0 + np.sqrt(1.25)) * step, rel=1e-5)
    # Straight-line closer to the goal than (4, 0), but its nearest nodes lie on the corridor cut off from
    # the goal: charged as far as the farthest connected node and one step more, plus its distance to them.
    inside = cost(z((4.5, 3.5))).item()
    assert inside == pytest.approx((19.0 + np.sqrt(0.5)) * step, rel=1e-5) and inside > on_path[4].item()


def test_graph_cost_agent_refuses_a_proprio_term():
    graph, _ = _corner_graph()
    graph.config = WaypointConfig(cost="graph", knn=3)
    cem = _RecordingCEM()
    cem.config = type("C", (), {"alpha_proprio": 1.0})
    with pytest.raises(ValueError, match="alpha-proprio 0"):
        WaypointAgent(cem, graph)


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="lookahead"):
        WaypointConfig(lookahead=0)
    with pytest.raises(ValueError, match="radius_quantile"):
        WaypointConfig(radius_quantile=0.0)
    with pytest.raises(ValueError, match="cost"):
        WaypointConfig(cost="straight")
    with pytest.raises(ValueError, match="snap"):
        WaypointConfig(snap=0.0)
    with pytest.raises(ValueError, match="latents must be"):
        LatentGraph(torch.zeros(3, 4), np.zeros(3))


def test_graph_from_dataset_encodes_the_cached_training_tokens(wall_checkpoint):
    from tcwm_gym.data.dataset import OfflineDataset
    from tcwm_gym.data.embed import EmbeddingCache
    from tcwm_gym.world_model import load_world_model

    ckpt, _ = wall_checkpoint
    wm = load_world_model(ckpt)
    train = wm.header["train"]
    graph = LatentGraph.from_dataset(wm, train["dataset"], train["train_episodes"], WaypointConfig(stride=2),
                                     cache=train["cache"])
    step = wm.frameskip * 2
    with OfflineDataset(train["dataset"]) as ds, EmbeddingCache(train["cache"], ds) as emb:
        e = train["train_episodes"][0]
        lengths = [ds.lengths[i] for i in train["train_episodes"]]
        tok = torch.as_tensor(emb.tokens(ds.names[e])[::step])
        expect = wm.encode_tokens(tok, ds.episode(e, keys=("proprio",))["proprio"][::step])
    assert len(graph.episode) == sum(len(range(0, n, step)) for n in lengths)
    assert torch.allclose(graph.latents[: len(expect)], expect.cpu(), atol=1e-6)
    assert set(graph.episode) == set(train["train_episodes"])


def test_plan_eval_runs_the_waypoint_planner(tmp_path, wall_checkpoint):
    ckpt, _ = wall_checkpoint
    cfg = PlanEvalConfig(checkpoint=str(ckpt), planner="waypoint", episodes=2, seed=99, max_steps=8, horizon=2,
                         samples=8, topk=2, iterations=1, execute=1, max_replans=4, wp_lookahead=1,
                         out=str(tmp_path / "wp"), strip_episodes=0)
    s = run_plan_eval(cfg, progress=False)
    assert s["planner"] == "waypoint" and s["episodes"] == 2 and not s["sim_feedback"]
    saved = json.loads((tmp_path / "wp" / "summary.json").read_text())
    assert saved["config"]["wp_lookahead"] == 1 and saved["waypoint"]["lookahead"] == 1
    assert saved["waypoint"]["nodes"] > 0 and saved["waypoint"]["edges"] > 0
    # Left unset, the lookahead follows the CEM horizon.
    s = run_plan_eval(PlanEvalConfig(**{**cfg.__dict__, "wp_lookahead": None, "horizon": 5, "episodes": 1,
                                        "out": str(tmp_path / "wp5")}), progress=False)
    assert s["waypoint"]["lookahead"] == 4
    # The cost-to-go variant plans through the same CEM (its budget, warm start and executed steps).
    s = run_plan_eval(PlanEvalConfig(**{**cfg.__dict__, "wp_cost": "graph", "wp_snap": 2.0, "episodes": 1,
                                        "out": str(tmp_path / "ctg")}), progress=False)
    assert s["waypoint"]["cost"] == "graph" and s["waypoint"]["snap"] == 2.0 and s["waypoint"]["edge_rms_median"] > 0
    assert s["env_steps_mean"] > 0
