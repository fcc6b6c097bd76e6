"""benchmarks.waypoint_graph: the edge check counts short cuts through the wall and only those, on Wall and PointMaze."""

from __future__ import annotations

import numpy as np
import torch

from agents.waypoints import LatentGraph, WaypointConfig
from benchmarks.waypoint_graph import edge_check


def test_edges_through_the_wall_are_counted_and_door_crossings_are_not():
    # Latents equal to the true positions: episode 0 crosses at the door (y = 30), episode 1 runs
    # along y = 10 on the left, episode 2 along y = 10 on the right, 4 px away across the wall.
    door = np.stack([np.arange(28.0, 37.0), np.full(9, 30.0)], 1)
    left = np.stack([np.arange(22.0, 31.0), np.full(9, 10.0)], 1)
    right = np.stack([np.arange(34.0, 43.0), np.full(9, 10.0)], 1)
    xy = np.concatenate([door, left, right]).astype(np.float32)
    ep = np.repeat([0, 1, 2], 9)
    near = LatentGraph(torch.as_tensor(xy)[:, None], ep, WaypointConfig(knn=2, radius_quantile=0.5))
    out = edge_check(near, xy)
    assert out["edges_between_sides"] == 1 and out["edges_through_wall"] == 0  # the door step only
    assert out["nodes"] == 27 and out["edge_len_median"] == 1.0 and out["units"] == "px"
    # A latent that cannot tell the corridors apart (the right one encoded like the left one):
    # the graph matches them across the wall and the check counts those short cuts.
    z = xy.copy()
    z[18:, 0] -= 12.0
    blind = LatentGraph(torch.as_tensor(z)[:, None], ep, WaypointConfig(knn=2, radius_quantile=0.5))
    assert edge_check(blind, xy)["edges_through_wall"] > 0


def test_pointmaze_edges_between_the_arms_are_short_cuts_and_the_connector_is_not():
    # U-maze cell (row, col) centres sit at x = col - 2, y = 2 - row. Episode 0 walks the upper arm (row 1)
    # into the connector column (x = 1) and down it; episode 1 walks the lower arm (row 3), 2 away.
    upper = np.stack([np.linspace(-1.0, 1.0, 9), np.full(9, 1.0)], 1)
    down = np.stack([np.full(8, 1.0), np.linspace(0.75, -1.0, 8)], 1)
    lower = np.stack([np.linspace(-1.0, 0.0, 9), np.full(9, -1.0)], 1)
    xy = np.concatenate([upper, down, lower]).astype(np.float32)
    ep = np.repeat([0, 1], [17, 9])
    honest = LatentGraph(torch.as_tensor(xy)[:, None], ep, WaypointConfig(knn=2, radius_quantile=0.5))
    out = edge_check(honest, xy, "pointmaze")
    assert out["task"] == "pointmaze" and out["units"] == "maze units"
    assert out["edges_between_sides"] == 0 and out["edges_through_wall"] == 0
    # Encode the lower arm like the upper one: the graph joins them straight through the inner wall.
    z = xy.copy()
    z[17:, 1] += 2.0
    blind = LatentGraph(torch.as_tensor(z)[:, None], ep, WaypointConfig(knn=2, radius_quantile=0.5))
    out = edge_check(blind, xy, "pointmaze")
    assert out["edges_through_wall"] > 0 and out["edges_through_wall"] == out["edges_between_sides"]
