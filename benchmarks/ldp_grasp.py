"""When do an LDP planner's plans close the gripper? Sampled plans against the IDM on the demo's own latents.

Usage::

    python -m benchmarks.ldp_grasp --planner runs/shipped/can/tcwm-s1/ldp-... \\
        --checkpoint runs/shipped/can/tcwm-s1/best.safetensors --data runs/ldp_data/can_s2.h5

On a robosuite task the grasp is one command: the gripper action (the last action dim) turns positive.
For every successful demo of ``--data`` (demos the planner never saw: another collection seed), at the
demo's first closing command and at ``--offsets`` env steps before it, the frame there is encoded and

* ``plans_closing``: the planner samples ``--samples`` plans, the IDM decodes each plan's executed
  ``H_a`` model steps, and the share of plans whose actions close the gripper within them is counted;
* ``medoid_closing``: whether the medoid plan's decoded actions (the ``ldp-...-k<K>`` rows' choice) close;
* ``idm_closing``: the IDM decoding the demo's *own* next ``H_a`` latents (the plan the demo took),
  ``--idm-draws`` times, the share of draws that close: what the IDM does given the right plan;
* ``demo_closing``: whether the demo's own actions close within those env steps (1 at the grasp, 0 well
  before it).

So a planner whose ``plans_closing`` stays low where ``idm_closing`` and ``demo_closing`` are 1 fails to
plan the grasp, not to execute it. Model and data only: no simulator is run. One row per
(planner, dataset, offset) in ``results/ldp_grasp_runs/``; ``ldp_grasp.{csv,md}`` is rebuilt from all
kept rows.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Any

import numpy as np
import torch

from benchmarks.common import keep_row, kept_rows, stamp, write_results

__all__ = ["GRASP_TASKS", "first_close", "grasp_stats", "run", "main"]

log = logging.getLogger(__name__)
NAME = "ldp_grasp"
GRASP_TASKS = ("lift", "can", "square")
"""Tasks whose last action dim is the gripper command (robosuite: positive closes)."""


def first_close(actions: np.ndarray) -> int | None:
    """Index of the first env step whose gripper command (the last action dim) closes, or None."""
    idx = np.flatnonzero(np.asarray(actions)[:, -1] > 0)
    return int(idx[0]) if idx.size else None


def _closes(actions: torch.Tensor, frameskip: int, action_dim: int) -> torch.Tensor:
    """Whether each decoded chunk ``(..., H, fs * A)`` holds a closing gripper command: ``(...)`` bool."""
    grip = actions.reshape(*actions.shape[:-2], -1, action_dim)[..., -1]
    return (grip > 0).any(dim=-1)


def grasp_stats(agent: Any, z: torch.Tensor, actions: np.ndarray, t: int, idm_draws: int = 16) -> dict[str, float]:
    """The four measures at frame ``t`` of one demo (per-patch latents ``z (T, N, d)``, env ``actions (T, A)``)."""
    from agents.ldp import medoid_index

    wm, h_a = agent.wm, agent.config.execute
    fs, adim = int(wm.frameskip), int(wm.action_dim)
    # A goal-conditioned planner is given the demo's final frame, the goal it was trained on.
    plans = agent.sample_plans(z[t], z[-1] if agent.config.goal_conditioned else None)
    prefix = plans[:, :h_a]
    c_now = agent.features(z[t])
    decoded = agent.decode_actions(c_now, prefix)  # (K, H_a, fs * A), one chain for all K
    medoid = agent.decode_actions(c_now, plans[medoid_index(plans)][:h_a])
    f = agent.features(z)
    nxt = [min(t + fs * (k + 1), len(f) - 1) for k in range(h_a)]  # the demo's own grid, padded at its end
    own = agent.decode_actions(c_now, f[nxt][None].expand(idm_draws, -1, -1))
    return {"plans_closing": float(_closes(decoded, fs, adim).float().mean()),
            "medoid_closing": float(_closes(medoid[None], fs, adim)[0]),
            "idm_closing": float(_closes(own, fs, adim).float().mean()),
            "demo_closing": float(np.any(actions[t:t + h_a * fs, -1] > 0))}


def run(planner: Path, checkpoint: Path, data: Path, offsets: tuple[int, ...] = (0, 2, 4, 8, 16),
        samples: int = 64, execute: int | None = None, demos: int = 30, idm_draws: int = 16,
        seed: int = 0) -> list[dict[str, Any]]:
    """Measure ``planner`` on the first ``demos`` successful demos of ``data``; keep and return one row per offset."""
    from tqdm import tqdm

    from agents.ldp import LDPAgent
    from agents.ldp_data import select_episodes
    from benchmarks.planning_ldp import keep_loss_curve, ldp_used
    from tcwm_gym.data.dataset import OfflineDataset
    from tcwm_gym.data.embed import EmbeddingCache, embedding_path
    from tcwm_gym.evaluation.rollout import encode_episode
    from tcwm_gym.world_model import load_world_model

    wm = load_world_model(checkpoint, load_encoder=False)
    if wm.task not in GRASP_TASKS:
        raise ValueError(f"task {wm.task!r} has no gripper command; use a checkpoint of {', '.join(GRASP_TASKS)}")
    agent = LDPAgent.load(planner, wm, seed=seed, execute=execute, plan_samples=samples)
    ds = OfflineDataset(data)
    ec = EmbeddingCache(embedding_path(ds.path, wm.header["encoder"]["name"]), ds)
    per: dict[int, list[dict[str, float]]] = {b: [] for b in offsets}
    try:
        eps, _ = select_episodes(ds)
        for i in tqdm(eps[:demos], desc=f"grasp {planner.name}", unit="demo"):
            ep = ds.episode(int(i), keys=("proprio", "actions"))
            t_close = first_close(ep["actions"])
            if t_close is None:  # a demo that never closes has no grasp to plan
                continue
            z = encode_episode(wm, ec.tokens(ds.names[int(i)]), ep["proprio"])
            for b in offsets:
                if t_close - b < 0:
                    continue
                agent.reset(seed * 100_003 + int(i) * 101 + b)  # deterministic, per demo and offset
                per[b].append(grasp_stats(agent, z, ep["actions"], t_close - b, idm_draws))
    finally:
        ec.close()
        ds.close()
    used = ldp_used(planner)
    rows = []
    for b, stats in per.items():
        mean = {k: float(np.mean([s[k] for s in stats])) if stats else float("nan") for k in
                ("plans_closing", "medoid_closing", "idm_closing", "demo_closing")}
        row = {"task": wm.task, "planner": planner.name, "condition": used["condition"], "demos_trained": used["demos"],
               "proprio_readout": used.get("proprio_readout", "none"), "planner_loss": used["planner_loss"],
               "dataset": data.name, "env_steps_before_close": b, "demos": len(stats),
               "samples": samples, "execute": agent.config.execute, **mean,
               **stamp(seed, planner=str(planner), checkpoint=str(checkpoint), dataset=str(data),
                       idm_draws=idm_draws)}
        keep_row(NAME, f"{wm.task}-{planner.name}-{data.stem}-x{agent.config.execute}-k{samples}-b{b}-s{seed}", row)
        rows.append(row)
    keep_loss_curve(planner, f"{NAME}-{wm.task}-{planner.name}")  # the planner's training curve beside its rows
    return rows


def write_table() -> None:
    """Rebuild ``ldp_grasp.{csv,md}`` from every kept row."""
    rows = kept_rows(NAME, order=lambda r: (r["task"], r["planner"], r["dataset"], r["execute"],
                                            r["env_steps_before_close"]))
    write_results(NAME, rows, "LDP: plans that close the gripper at held-out demos' grasps",
                  "plans_closing: share of the sampled plans whose IDM-decoded executed steps close the gripper; "
                  "medoid_closing: share of demos where the medoid plan's do; idm_closing: the IDM on the demo's own "
                  "next latents; demo_closing: the demo's own actions. Means over the held-out demos.")


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--planner", type=Path, required=True, help="trained LDP folder (ldp.pt + ldp.json)")
    p.add_argument("--checkpoint", type=Path, required=True, help="the world model the planner plans in")
    p.add_argument("--data", type=Path, required=True, help="held-out demos (their token cache: `tcwm embed`)")
    p.add_argument("--offsets", type=int, nargs="+", default=[0, 2, 4, 8, 16],
                   help="env steps before the demo's first closing command to plan from")
    p.add_argument("--samples", type=int, default=64, help="plans sampled per frame (K)")
    p.add_argument("--execute", type=int, default=None, help="model steps H_a decoded per plan (default: trained)")
    p.add_argument("--demos", type=int, default=30, help="successful demos of --data used")
    p.add_argument("--idm-draws", type=int, default=16, help="IDM decodings of the demo's own latents per frame")
    p.add_argument("--seed", type=int, default=0, help="seed of the sampling noise")
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    torch.set_num_threads(1)
    run(a.planner, a.checkpoint, a.data, tuple(a.offsets), a.samples, a.execute, a.demos, a.idm_draws, a.seed)
    write_table()


if __name__ == "__main__":
    main()
