"""The waypoint planner's latent graph on Wall and PointMaze, checked against the true states it came from.

Usage::

    python -m benchmarks.waypoint_graph [--checkpoint tcwm_gym/assets/checkpoints/wall.safetensors]
    python -m benchmarks.waypoint_graph --checkpoint tcwm_gym/assets/checkpoints/pointmaze.safetensors

The graph (:mod:`agents.waypoints`) is built from latents only; the dataset's recorded positions
are used here, never by the planner, to check it: how far apart the two ends of its edges are
(pixels on Wall, maze units on PointMaze), and how many edges join the two sides of the wall
anywhere but at its opening (a short cut through the wall, which would send the planner into
it). Wall's sides are its two rooms and the opening its door; PointMaze's sides are the two arms
of the U on either side of its inner wall (maze rows 1 and 3, columns 1-2), which only column 3
joins, so every edge between them is a short cut. Writes ``results/waypoint_graph.{csv,md}`` (one
row per task and radius quantile; rows of the other task are kept) and
``results/waypoint_graph[_pointmaze].png`` (the edges drawn at their true positions, and one
planned path from one side to the other).
"""

from __future__ import annotations

import argparse
import csv
import logging
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import RESULTS, stamp, write_results

DEFAULT_CKPT = "tcwm_gym/assets/checkpoints/wall.safetensors"


def node_states(wm, graph) -> np.ndarray:
    """Dot positions ``(M, 2)`` of the graph's nodes, from the dataset (for checking only)."""
    from tcwm_gym.data.dataset import OfflineDataset

    with OfflineDataset(wm.header["train"]["dataset"]) as ds:
        states = {e: ds.episode(e, keys=("states",))["states"] for e in dict.fromkeys(graph.episode.tolist())}
    return np.stack([states[e][f, :2] for e, f in zip(graph.episode.tolist(), graph.frame.tolist())])


def regions(task: str, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per node: which side of the wall it is on (0 / 1, or -1 for neither) and whether it is in the opening."""
    if task == "wall":
        from tcwm_gym.tasks.wall import DOOR_Y, WALL_X

        return (xy[:, 0] > WALL_X).astype(int), (xy[:, 1] > DOOR_Y[0]) & (xy[:, 1] < DOOR_Y[1])
    from tcwm_gym.tasks.pointmaze import PointMazeTask

    maze = PointMazeTask()
    try:
        maze.reset(seed=0)
        cells = np.array([maze.cell_of(p) for p in xy])
    finally:
        maze.close()
    arm = cells[:, 1] < 3  # columns 1-2: the arms either side of the inner wall; column 3 joins them
    side = np.where(arm & (cells[:, 0] == 1), 0, np.where(arm & (cells[:, 0] == 3), 1, -1))
    return side, np.zeros(len(xy), bool)


def edge_check(graph, xy: np.ndarray, task: str = "wall") -> dict[str, float]:
    """Edge lengths (in the task's position units) and the edges that cross the wall away from its opening."""
    a = graph.adjacency.tocoo()
    keep = a.row < a.col  # each undirected edge once
    i, j = a.row[keep], a.col[keep]
    length = np.linalg.norm(xy[i] - xy[j], axis=1)
    side, gate = regions(task, xy)
    cross = (side[i] >= 0) & (side[j] >= 0) & (side[i] != side[j])
    return {"task": task, "units": "px" if task == "wall" else "maze units", "nodes": len(xy), "edges": len(i),
            "radius": graph.radius, "edge_len_median": float(np.median(length)),
            "edge_len_p95": float(np.quantile(length, 0.95)), "edges_between_sides": int(cross.sum()),
            "edges_through_wall": int((cross & ~(gate[i] | gate[j])).sum())}


def plot(graph, xy: np.ndarray, path: list[int], out: Path, task: str = "wall") -> None:
    """Edges at their true positions (grey), the walls, and one planned path (red)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    a = graph.adjacency.tocoo()
    keep = a.row < a.col
    fig = Figure(figsize=(4.5, 4.5))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    segs = np.stack([xy[a.row[keep]], xy[a.col[keep]]], 1)
    ax.add_collection(LineCollection(segs, colors="0.6", linewidths=0.2, alpha=0.4))
    if task == "wall":
        from tcwm_gym.tasks.wall import DOOR_Y, WALL_X

        ax.plot([WALL_X, WALL_X], [0, DOOR_Y[0]], color="k", lw=3)
        ax.plot([WALL_X, WALL_X], [DOOR_Y[1], 64], color="k", lw=3)
        ax.set_xlim(0, 64)
        ax.set_ylim(64, 0)
    else:  # the U-maze's inner wall: cells (2, 1) and (2, 2), 1 x 1 each, centred at x = -1, 0, y = 0
        ax.add_patch(Rectangle((-1.5, -0.5), 2.0, 1.0, color="k"))
        ax.set_xlim(-1.5, 1.5)
        ax.set_ylim(-1.5, 1.5)
    ax.plot(xy[path, 0], xy[path, 1], "-o", color="C3", ms=3, lw=1.5, label=f"planned path ({len(path) - 1} hops)")
    ax.set_aspect("equal")
    ax.set_title(f"{'Wall' if task == 'wall' else 'PointMaze'}: latent-graph edges at their true positions",
                 fontsize=9)
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(out, dpi=110)


def main(argv: list[str] | None = None) -> None:
    import torch

    from agents.waypoints import LatentGraph, WaypointConfig
    from tcwm_gym.world_model import load_world_model

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", default=DEFAULT_CKPT, help="a Wall or PointMaze checkpoint with its training data")
    p.add_argument("--quantiles", nargs="+", type=float, default=[0.25, 0.5, 1.0], help="radius quantiles")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    torch.set_num_threads(1)
    wm = load_world_model(args.checkpoint)
    if wm.task not in ("wall", "pointmaze"):
        raise SystemExit(f"benchmarks.waypoint_graph: error: {args.checkpoint} is a {wm.task} model; pass a Wall "
                         "or PointMaze one")
    train = wm.header["train"]
    rows = [r for r in previous_rows() if r.get("task", "wall") != wm.task]
    for q in args.quantiles:
        graph = LatentGraph.from_dataset(wm, train["dataset"], train.get("train_episodes"),
                                         WaypointConfig(radius_quantile=q), cache=train.get("cache"))
        xy = node_states(wm, graph)
        rows.append({"radius_quantile": q, **edge_check(graph, xy, wm.task),
                     **stamp(int(train.get("seed", 0)), checkpoint=Path(args.checkpoint).name)})
        if q == WaypointConfig().radius_quantile:
            side, _ = regions(wm.task, xy)
            start, end = (int(np.argmin(xy[:, 0])), int(np.argmax(xy[:, 0]))) if wm.task == "wall" else \
                (int(np.flatnonzero(side == 1)[0]), int(np.flatnonzero(side == 0)[0]))
            name = "waypoint_graph.png" if wm.task == "wall" else f"waypoint_graph_{wm.task}.png"
            plot(graph, xy, graph.path(start, end), RESULTS / name, wm.task)
    rows.sort(key=lambda r: (r["task"], float(r["radius_quantile"])))
    rows = [{"task": r["task"], **r} for r in rows]  # task first
    write_results("waypoint_graph", rows, "Waypoint graph on Wall and PointMaze, checked against the recorded positions",
                  notes="Nodes: every model step of the checkpoint's training episodes. edges_through_wall: edges "
                        "joining the two sides of the wall (Wall: the rooms, neither end in the door's y span; "
                        "PointMaze: the U's two arms either side of its inner wall) - short cuts through the "
                        "wall. Positions are the dataset's states, used for this check only.")


def previous_rows() -> list[dict[str, Any]]:
    """The rows already in ``results/waypoint_graph.csv`` (rows from before the task column are Wall's)."""
    path = RESULTS / "waypoint_graph.csv"
    if not path.exists():
        return []
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:  # the first Wall rows named their columns by pixels and rooms
        r.setdefault("task", "wall")
        r.setdefault("units", "px")
        for old, new in (("edge_px_median", "edge_len_median"), ("edge_px_p95", "edge_len_p95"),
                         ("edges_between_rooms", "edges_between_sides")):
            if old in r:
                r[new] = r.pop(old)
        for k, v in r.items():  # numbers back from their CSV text, so the table formats them alike
            r[k] = _number(v)
    return rows


def _number(v: str) -> Any:
    try:
        return int(v)
    except ValueError:
        try:
            return float(v)
        except ValueError:
            return v


if __name__ == "__main__":
    main()
