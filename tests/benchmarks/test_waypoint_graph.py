"""benchmarks.waypoint_graph: the edge check counts short cuts through the wall and only those."""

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
    assert out["edges_between_rooms"] == 1 and out["edges_through_wall"] == 0  # the door step only
    assert out["nodes"] == 27 and out["edge_px_median"] == 1.0
    # A latent that cannot tell the corridors apart (the right one encoded like the left one):
    # the graph matches them across the wall and the check counts those short cuts.
    z = xy.copy()
    z[18:, 0] -= 12.0
    blind = LatentGraph(torch.as_tensor(z)[:, None], ep, WaypointConfig(knn=2, radius_quantile=0.5))
    assert edge_check(blind, xy)["edges_through_wall"] > 0
