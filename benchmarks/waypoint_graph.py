"""The waypoint planner's latent graph on Wall, checked against the true states it came from.

Usage::

    python -m benchmarks.waypoint_graph [--checkpoint tcwm_gym/assets/checkpoints/wall.safetensors]

The graph (:mod:`agents.waypoints`) is built from latents only; the dataset's recorded dot
positions are used here, never by the planner, to check it: how far apart (in pixels) the
two ends of its edges are, and how many edges join the two rooms anywhere but at the door
(a short cut through the wall, which would send the planner into it). Writes
``results/waypoint_graph.{csv,md}`` (one row per radius quantile) and
``results/waypoint_graph.png`` (the edges drawn at their true positions, and one planned
path from one room to the other).
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import numpy as np

from benchmarks.common import RESULTS, stamp, write_results

DEFAULT_CKPT = "tcwm_gym/assets/checkpoints/wall.safetensors"


def node_states(wm, graph) -> np.ndarray:
    """Dot positions ``(M, 2)`` of the graph's nodes, from the dataset (for checking only)."""
    from tcwm_gym.data.dataset import OfflineDataset

    with OfflineDataset(wm.header["train"]["dataset"]) as ds:
        states = {e: ds.episode(e, keys=("states",))["states"] for e in dict.fromkeys(graph.episode.tolist())}
    return np.stack([states[e][f, :2] for e, f in zip(graph.episode.tolist(), graph.frame.tolist())])


def edge_check(graph, xy: np.ndarray) -> dict[str, float]:
    """Edge lengths in pixels and the edges that cross the wall away from the door."""
    from tcwm_gym.tasks.wall import DOOR_Y, WALL_X

    a = graph.adjacency.tocoo()
    keep = a.row < a.col  # each undirected edge once
    i, j = a.row[keep], a.col[keep]
    length = np.linalg.norm(xy[i] - xy[j], axis=1)
    side = xy[:, 0] > WALL_X
    at_door = (xy[:, 1] > DOOR_Y[0]) & (xy[:, 1] < DOOR_Y[1])
    cross = side[i] != side[j]
    return {"nodes": len(xy), "edges": len(i), "radius": graph.radius, "edge_px_median": float(np.median(length)),
            "edge_px_p95": float(np.quantile(length, 0.95)), "edges_between_rooms": int(cross.sum()),
            "edges_through_wall": int((cross & ~(at_door[i] | at_door[j])).sum())}


def plot(graph, xy: np.ndarray, path: list[int], out: Path) -> None:
    """Edges at their true positions (grey), the wall, and one planned path (red)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    from tcwm_gym.tasks.wall import DOOR_Y, WALL_X

    a = graph.adjacency.tocoo()
    keep = a.row < a.col
    fig = Figure(figsize=(4.5, 4.5))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    segs = np.stack([xy[a.row[keep]], xy[a.col[keep]]], 1)
    ax.add_collection(LineCollection(segs, colors="0.6", linewidths=0.2, alpha=0.4))
    ax.plot([WALL_X, WALL_X], [0, DOOR_Y[0]], color="k", lw=3)
    ax.plot([WALL_X, WALL_X], [DOOR_Y[1], 64], color="k", lw=3)
    ax.plot(xy[path, 0], xy[path, 1], "-o", color="C3", ms=3, lw=1.5, label=f"planned path ({len(path) - 1} hops)")
    ax.set_xlim(0, 64)
    ax.set_ylim(64, 0)
    ax.set_aspect("equal")
    ax.set_title("Wall: latent-graph edges at their true positions", fontsize=9)
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(out, dpi=110)


def main(argv: list[str] | None = None) -> None:
    import torch

    from agents.waypoints import LatentGraph, WaypointConfig
    from tcwm_gym.world_model import load_world_model

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", default=DEFAULT_CKPT, help="a Wall checkpoint with its training data")
    p.add_argument("--quantiles", nargs="+", type=float, default=[0.25, 0.5, 1.0], help="radius quantiles")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    torch.set_num_threads(1)
    wm = load_world_model(args.checkpoint)
    if wm.task != "wall":
        raise SystemExit(f"benchmarks.waypoint_graph: error: {args.checkpoint} is a {wm.task} model; pass a Wall one")
    train = wm.header["train"]
    rows = []
    for q in args.quantiles:
        graph = LatentGraph.from_dataset(wm, train["dataset"], train.get("train_episodes"),
                                         WaypointConfig(radius_quantile=q), cache=train.get("cache"))
        xy = node_states(wm, graph)
        rows.append({"radius_quantile": q, **edge_check(graph, xy),
                     **stamp(int(train.get("seed", 0)), checkpoint=Path(args.checkpoint).name)})
        if q == WaypointConfig().radius_quantile:
            left, right = int(np.argmin(xy[:, 0])), int(np.argmax(xy[:, 0]))
            plot(graph, xy, graph.path(left, right), RESULTS / "waypoint_graph.png")
    write_results("waypoint_graph", rows, "Waypoint graph on Wall, checked against the recorded dot positions",
                  notes="Nodes: every model step of the checkpoint's training episodes. edges_through_wall: edges "
                        "joining the two rooms with neither end in the door's y span (a short cut through the "
                        "wall). Positions are the dataset's states, used for this check only.")


if __name__ == "__main__":
    main()
