"""Waypoints among the dataset's latents: CEM-MPC toward a subgoal on a latent graph.

Short-horizon CEM with a latent-distance cost is greedy: on Wall, with the goal in the
other room, the cheapest plan slides along the wall toward the goal and stalls there, a
local minimum that the simulator oracle shares (same CEM, same greedy cost). The fix uses
only what a user has, the world model and its training data, never the simulator:

1. **Graph.** Every ``stride``-th model step of the training episodes is encoded with the
   model (from the token cache) into a node. Consecutive nodes of an episode are joined
   (the data policy *did* move between them), and each node is joined to its ``knn``
   nearest nodes of other episodes when their latent distance is at most the
   ``radius_quantile`` quantile of the consecutive-node distances (two recordings of
   the same place). Edges have unit length, so path length counts strides; the graph
   is undirected (navigation data can be driven both ways).
2. **Path.** At each replanning the current latent and the goal latent are matched to
   their nearest nodes and the shortest path between them is found (Dijkstra from the
   goal node, cached per goal).
3. **Subgoal** (``cost="subgoal"``). CEM's goal is the node ``lookahead`` hops along that
   path (about what the CEM horizon can reach); once the goal node is within ``lookahead``
   hops, the goal itself. The cost, horizon, sampling and MPC loop are CEM's own
   (:class:`~agents.cem.CEMAgent`), so everything CEM reports still holds.
3'. **Cost-to-go** (``cost="graph"``). A subgoal a fixed number of hops ahead paces the agent
   at the data policy's speed (a hop is one model step of *recorded* motion; on PointMaze's
   slow random data a few hundredths of the maze). Instead CEM minimises the graph's
   cost-to-go at its last predicted latent ``z``: the shortest-path length to the goal node
   with each edge weighted by its latent distance (RMS over the latent's entries), so the
   cost falls smoothly with every bit of progress (hop counts are too coarse: same-place
   matches make a few hops span a large part of the maze). ``z`` is matched to its ``knn``
   nearest nodes (the goal latent counts as one, at length 0) and costs
   ``min_j [length(j -> goal) + snap * rms(z - n_j)]`` over them; a node cut off from the goal
   counts as far as the farthest connected node and one more step. Only the *nearest* nodes
   count because latent distances saturate between far-apart frames: a plan pressed against
   a wall matches the nodes on its own side, which the graph charges the long way round, so
   the cheapest plan goes as far along the shortest path as the horizon allows.

A short cut across a wall needs two nodes on its two sides among each other's ``knn``
nearest and within the radius, i.e. a latent that cannot tell the two sides apart.
``benchmarks.waypoint_graph`` checks the shipped Wall graph against the recorded positions:
no edge joins the rooms away from the door, and there the ``knn`` limit binds before the
radius does. The graph costs one encoding pass over the nodes (cached tokens, no images)
and ``O(M * knn)`` memory.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any, Callable, Literal

import numpy as np
import torch
from torch import Tensor

from agents.common import as_single, split_frameskip

__all__ = ["WaypointConfig", "LatentGraph", "WaypointAgent"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class WaypointConfig:
    """Settings of the latent waypoint graph (``tcwm plan --planner waypoint``)."""

    stride: int = 1
    """Model steps between consecutive nodes of an episode."""
    max_nodes: int = 8000
    """Nodes at most (episodes are subsampled evenly beyond it)."""
    knn: int = 8
    """Neighbours from other episodes considered per node."""
    radius_quantile: float = 0.5
    """Cross-episode edges need a distance at most this quantile of consecutive-node distances."""
    lookahead: int = 4
    """Path hops between the current node and the subgoal (``cost="subgoal"``)."""
    cost: Literal["subgoal", "graph"] = "subgoal"
    """subgoal: CEM aims at the node ``lookahead`` hops along the path; graph: CEM minimises the graph's cost-to-go."""
    snap: float = 1.0
    """graph: weight of a state's latent RMS distance to its matched node, beside the path length."""

    def __post_init__(self) -> None:
        for name in ("stride", "max_nodes", "knn", "lookahead"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"WaypointConfig.{name}={getattr(self, name)} must be >= 1")
        if not 0.0 < self.radius_quantile <= 1.0:
            raise ValueError(f"WaypointConfig.radius_quantile={self.radius_quantile} must be in (0, 1]")
        if self.cost not in ("subgoal", "graph"):
            raise ValueError(f"WaypointConfig.cost={self.cost!r} must be 'subgoal' or 'graph'")
        if not self.snap > 0:
            raise ValueError(f"WaypointConfig.snap={self.snap} must be > 0")


def _flat(z: Tensor) -> Tensor:
    """``(..., N, d)`` latents as ``(B, N * d)`` rows (the CEM cost is their mean squared error)."""
    return z.reshape(-1, z.shape[-2] * z.shape[-1]).float()


class LatentGraph:
    """Nodes = encoded dataset frames; edges = recorded transitions and same-place matches.

    Args:
        latents: node latents ``(M, N, d)``.
        episode: episode index of each node ``(M,)``; nodes of one episode are in time order.
        config: graph settings.
        proprio: raw proprio of each node ``(M, P)`` (the goal of CEM's proprio term at a waypoint).
        frame: index of each node's frame in its episode ``(M,)`` (env steps), when known.
    """

    def __init__(self, latents: Tensor, episode: np.ndarray, config: WaypointConfig = WaypointConfig(),
                 proprio: np.ndarray | None = None, frame: np.ndarray | None = None) -> None:
        from scipy.sparse import coo_matrix

        if latents.ndim != 3 or latents.shape[0] != len(episode) or latents.shape[0] < 2:
            raise ValueError(f"latents must be (M >= 2, N, d) with one episode id each, got "
                             f"{tuple(latents.shape)} and {len(episode)} ids")
        self.config = config
        self.latents = latents.float().cpu()
        self._flat = _flat(self.latents)
        self.episode = np.asarray(episode)
        self.proprio = None if proprio is None else np.asarray(proprio, np.float32)
        self.frame = None if frame is None else np.asarray(frame, np.int64)
        same = self.episode[1:] == self.episode[:-1]
        src_t = np.flatnonzero(same)
        d_t = (self._flat[src_t + 1] - self._flat[src_t]).pow(2).mean(1).numpy()
        self.radius = float(np.quantile(d_t, config.radius_quantile)) if len(d_t) else 0.0
        src_k, dst_k = self._matches()
        rows = np.concatenate([src_t, src_k])
        cols = np.concatenate([src_t + 1, dst_k])
        m = len(self.episode)
        adj = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(m, m)).tocsr()
        self.adjacency = ((adj + adj.T) > 0).astype(np.float64)
        # The same edges weighted by their latent RMS distance (a floor keeps identical frames joined).
        a = self.adjacency.tocoo()
        w = (self._flat[a.row] - self._flat[a.col]).pow(2).mean(1).sqrt().clamp_min(1e-6).numpy()
        self.lengths = coo_matrix((w, (a.row, a.col)), shape=(m, m)).tocsr()
        self.num_edges = int(self.adjacency.nnz // 2)
        self.cross_edges = len(src_k)
        self._tree: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._length: dict[int, np.ndarray] = {}
        log.info("latent graph: %d nodes, %d edges (%d same-place matches, radius %.4g)", m, self.num_edges,
                 self.cross_edges, self.radius)

    def _matches(self, chunk: int = 1024) -> tuple[np.ndarray, np.ndarray]:
        """Pairs of nodes from different episodes within ``radius`` (at most ``knn`` per node)."""
        src, dst = [], []
        k = min(self.config.knn + 1, len(self.episode))
        eps = torch.as_tensor(self.episode)
        for i in range(0, len(self.episode), chunk):
            d = torch.cdist(self._flat[i:i + chunk], self._flat).pow(2) / self._flat.shape[1]
            d[eps[i:i + chunk, None] == eps[None]] = float("inf")  # same episode: the temporal edges
            val, idx = d.topk(k, dim=1, largest=False)
            keep = val <= self.radius
            rows = torch.arange(i, i + len(val))[:, None].expand_as(idx)
            src.append(rows[keep].numpy())
            dst.append(idx[keep].numpy())
        return np.concatenate(src), np.concatenate(dst)

    @classmethod
    def from_dataset(cls, wm: Any, dataset: str, episodes: list[int] | None = None,
                     config: WaypointConfig = WaypointConfig(), cache: str | None = None) -> "LatentGraph":
        """The graph of ``episodes`` (default all) of ``dataset``, encoded by ``wm``.

        Tokens come from the dataset's embedding cache (``tcwm embed``; ``cache`` or the
        default path for the model's encoder), so no image is encoded here.

        Raises:
            DatasetError: the cache is missing or was computed from another dataset.
        """
        from tcwm_gym.data.dataset import OfflineDataset
        from tcwm_gym.data.embed import EmbeddingCache, embedding_path

        encoder = wm.header.get("encoder", {}).get("name", "efficientnet-lite0")
        step = int(wm.frameskip) * config.stride
        with OfflineDataset(dataset) as ds, EmbeddingCache(cache or embedding_path(dataset, encoder), ds) as emb:
            ids = list(range(len(ds))) if episodes is None else [int(e) for e in episodes]
            per_ep = max(2, config.max_nodes // max(1, len(ids)))
            zs, ep_of, props, frames = [], [], [], []
            for e in ids:
                proprio = ds.episode(e, keys=("proprio",))["proprio"]
                idx = np.arange(0, len(proprio), step)[:per_ep]
                if len(idx) < 2:
                    continue
                tok = torch.as_tensor(emb.tokens(ds.names[e])[idx])
                zs.append(wm.encode_tokens(tok, proprio[idx]).cpu())
                ep_of.append(np.full(len(idx), e))
                props.append(proprio[idx])
                frames.append(idx)
        if not zs:
            raise ValueError(f"{dataset}: no episode has two nodes at stride {step} env steps; lower --wp-stride")
        return cls(torch.cat(zs), np.concatenate(ep_of), config, proprio=np.concatenate(props),
                   frame=np.concatenate(frames))

    def nearest(self, z: Tensor) -> int:
        """Index of the node closest to latent ``z`` ``(N, d)`` or ``(1, N, d)``."""
        return int((self._flat - _flat(z.cpu())).pow(2).sum(1).argmin())

    def path(self, start: int, goal: int) -> list[int]:
        """Node indices from ``start`` to ``goal`` (``[start]`` alone when they are not connected)."""
        dist, pred = self._from_goal(goal)
        if not np.isfinite(dist[start]):
            return [start]
        out = [start]
        while out[-1] != goal:
            out.append(int(pred[out[-1]]))
        return out

    def _from_goal(self, goal: int) -> tuple[np.ndarray, np.ndarray]:
        """Hops from every node to ``goal`` and the predecessors toward it (Dijkstra, cached per goal)."""
        from scipy.sparse.csgraph import dijkstra

        if goal not in self._tree:
            self._tree[goal] = dijkstra(self.adjacency, directed=False, indices=goal, return_predecessors=True,
                                        unweighted=True)
        return self._tree[goal]

    def length_to(self, goal: int) -> np.ndarray:
        """Shortest-path length from every node to ``goal``, edges weighted by latent RMS distance (cached)."""
        from scipy.sparse.csgraph import dijkstra

        if goal not in self._length:
            self._length[goal] = dijkstra(self.lengths, directed=False, indices=goal)
        return self._length[goal]

    def cost_to_go(self, z_goal: Tensor) -> Callable[[Tensor], Tensor]:
        """The graph's cost-to-go toward ``z_goal`` (module docstring, 3'): latents ``(S, N, d)`` -> ``(S,)``."""
        dist = self.length_to(self.nearest(z_goal))
        finite = np.isfinite(dist)
        far = float(dist[finite].max()) + float(np.median(self.lengths.data))
        offset = torch.as_tensor(np.concatenate([[0.0], np.where(finite, dist, far)]), dtype=torch.float32)
        nodes = torch.cat([_flat(z_goal.cpu()), self._flat])  # the goal latent first, at length 0
        scale = self.config.snap / np.sqrt(self._flat.shape[1])  # Euclidean distance -> RMS over the entries
        k = min(self.config.knn, len(nodes))

        def cost(z: Tensor) -> Tensor:
            d, idx = torch.cdist(_flat(z.detach().cpu()), nodes).topk(k, dim=1, largest=False)
            return (offset[idx] + scale * d).min(1).values.to(z.device)

        return cost

    def subgoal(self, z_now: Tensor, z_goal: Tensor) -> tuple[Tensor, dict[str, Any]]:
        """The latent CEM should aim at next, and how it was chosen."""
        start, goal = self.nearest(z_now), self.nearest(z_goal)
        path = self.path(start, goal)
        hops = len(path) - 1
        if hops <= self.config.lookahead:  # also when the two are not connected: aim at the goal itself
            return z_goal, {"hops": hops, "waypoint": None}
        node = path[self.config.lookahead]
        return self.latents[node][None].to(z_goal.device, z_goal.dtype), {"hops": hops, "waypoint": node}


class WaypointAgent:
    """CEM-MPC toward the next waypoint of a :class:`LatentGraph` path, or on its cost-to-go
    (``graph.config.cost``; module docstring).

    Args:
        cem: the CEM agent that plans each step (its cost, horizon and MPC loop).
        graph: the latent graph of the model's training data.
    """

    def __init__(self, cem: Any, graph: LatentGraph) -> None:
        if graph.config.cost == "graph" and cem.config.alpha_proprio > 0:
            raise ValueError("the graph cost-to-go has no proprio term; set --alpha-proprio 0 or --wp-cost subgoal")
        self.cem, self.graph = cem, graph
        self.last_subgoal: dict[str, Any] = {}

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode (CEM's warm start and budget)."""
        self.cem.reset(seed)

    @property
    def exhausted(self) -> bool:
        """Whether CEM's replanning budget is spent."""
        return bool(self.cem.exhausted)

    def env_actions(self, z_now: Tensor, z_goal: Tensor, goal_proprio: Any = None, a_hist: Any = None,
                    stop: Any = None) -> np.ndarray:
        """One receding-horizon plan toward the current subgoal, split into env steps."""
        z_cur = z_now[-1:] if z_now.ndim == 3 and z_now.shape[0] > 1 else z_now
        if self.graph.config.cost == "graph":
            self.last_subgoal = {"hops": None, "waypoint": None}
            cost = self._graph_cost(z_now, z_goal, a_hist)
            return split_frameskip(self.cem.act_cost(cost, stop=stop), self.cem.wm.frameskip)
        target, info = self.graph.subgoal(z_cur, z_goal)
        if info["waypoint"] is not None and self.graph.proprio is not None:
            goal_proprio = self.graph.proprio[info["waypoint"]]  # the recorded proprio of the waypoint frame
        self.last_subgoal = info
        return self.cem.env_actions(z_now, target, goal_proprio=goal_proprio, a_hist=a_hist, stop=stop)

    def _graph_cost(self, z_now: Tensor, z_goal: Tensor, a_hist: Any) -> Callable[[Tensor], Tensor]:
        """Raw actions ``(S, K, fs * A)`` -> the cost-to-go of each rollout's last latent."""
        from agents.objectives import batched_rollout

        imagine = batched_rollout(self.cem.wm, z_now, a_hist, self.cem.rollout)
        to_go = self.graph.cost_to_go(as_single(z_goal, self.cem.wm.device))
        return lambda actions: to_go(imagine(actions)[:, -1])
