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
  before it);
* ``latent_closing``: the share of plans whose executed latents themselves show the fingers closing, read
  by a ridge map from the planner's features to the finger opening (the two finger joints of the proprio),
  fitted on the *other* held-out demos (leave one demo out); a plan "closes" when the opening it implies
  drops by more than half the median drop of those demos over the H_a steps after their grasp;
  ``own_latent_closing``: the demo's own next latents under the same test (its calibration);
  ``idm_agrees``: the share of plans where the IDM's decoded command and the latent test agree.

A low ``latent_closing`` says the plans do not hold a grasp; a high one with low ``plans_closing`` says the
IDM misreads plans that do.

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

__all__ = ["GRASP_TASKS", "first_close", "opening", "fit_opening", "grasp_stats", "run", "main"]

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


def opening(proprio: np.ndarray) -> np.ndarray:
    """The gripper's finger opening ``(T,)`` from robosuite proprio ``(T, 43)``: the two finger joints' difference."""
    from tcwm_gym.tasks.robosuite_base import PROPRIO_KEYS

    start = 0
    for key, n in PROPRIO_KEYS:
        if key == "robot0_gripper_qpos":
            q = np.asarray(proprio, np.float64)[:, start:start + n]
            return q[:, 0] - q[:, 1]
        start += n
    raise KeyError("robot0_gripper_qpos")  # pragma: no cover - PROPRIO_KEYS names it


def fit_opening(features: list[np.ndarray], openings: list[np.ndarray], drop_steps: int,
                closes: list[int], ridge: float = 1e-3) -> tuple[np.ndarray, float, float]:
    """Ridge map from features to the finger opening over several demos, and the demos' median grasp drop.

    Returns ``(w (d,), b, drop)``: ``f @ w + b`` predicts the opening; ``drop`` is the median over the demos
    of the opening at their first closing command minus the opening ``drop_steps`` env steps later.
    """
    from agents.ldp_data import proprio_ridge

    x = np.concatenate(features).astype(np.float64)
    y = np.concatenate(openings)
    mu, sd = x.mean(0), np.maximum(x.std(0), 1e-6)
    # The shared ridge maps to the standardised opening; scaled back to the opening's own units.
    w = proprio_ridge((x - mu) / sd, y[:, None], ridge)[:, 0] * y.std() / sd
    drops = [o[c] - o[min(c + drop_steps, len(o) - 1)] for o, c in zip(openings, closes)]
    return w, float(y.mean() - mu @ w), float(np.median(drops))


def grasp_stats(agent: Any, z: torch.Tensor, actions: np.ndarray, t: int, idm_draws: int = 16,
                opening_map: tuple[np.ndarray, float, float] | None = None) -> dict[str, float]:
    """The measures at frame ``t`` of one demo (per-patch latents ``z (T, N, d)``, env ``actions (T, A)``).

    ``opening_map`` (:func:`fit_opening`, fitted without this demo) adds the latent test of a grasp.
    """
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
    idm_closes = _closes(decoded, fs, adim)
    out = {"plans_closing": float(idm_closes.float().mean()),
           "medoid_closing": float(_closes(medoid[None], fs, adim)[0]),
           "idm_closing": float(_closes(own, fs, adim).float().mean()),
           "demo_closing": float(np.any(actions[t:t + h_a * fs, -1] > 0))}
    if opening_map is not None:
        w, b, drop = opening_map
        w_t = torch.as_tensor(w, dtype=prefix.dtype)
        now = float(f[t] @ w_t + b)
        planned = (prefix @ w_t + b).amin(dim=-1)  # the smallest opening a plan reaches in its executed steps
        latent = now - planned > 0.5 * drop
        out.update(latent_closing=float(latent.float().mean()),
                   own_latent_closing=float(now - float((f[nxt] @ w_t + b).min()) > 0.5 * drop),
                   idm_agrees=float((latent == idm_closes).float().mean()))
    return out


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
    demos_seen: list[tuple[int, Any, np.ndarray, int, np.ndarray]] = []  # index, latents, actions, close, opening
    try:
        eps, _ = select_episodes(ds)
        for i in eps[:demos]:
            ep = ds.episode(int(i), keys=("proprio", "actions"))
            t_close = first_close(ep["actions"])
            if t_close is None:  # a demo that never closes has no grasp to plan
                continue
            z = encode_episode(wm, ec.tokens(ds.names[int(i)]), ep["proprio"])
            demos_seen.append((int(i), z, ep["actions"], t_close, opening(ep["proprio"])))
    finally:
        ec.close()
        ds.close()
    feats = [agent.features(d[1]).numpy() for d in demos_seen]
    drop_steps = agent.config.execute * int(wm.frameskip)
    for j, (i, z, actions, t_close, _) in enumerate(tqdm(demos_seen, desc=f"grasp {planner.name}", unit="demo")):
        others = [k for k in range(len(demos_seen)) if k != j]
        omap = fit_opening([feats[k] for k in others], [demos_seen[k][4] for k in others], drop_steps,
                           [demos_seen[k][3] for k in others]) if others else None
        for b in offsets:
            if t_close - b < 0:
                continue
            agent.reset(seed * 100_003 + i * 101 + b)  # deterministic, per demo and offset
            per[b].append(grasp_stats(agent, z, actions, t_close - b, idm_draws, omap))
    used = ldp_used(planner)
    rows = []
    for b, stats in per.items():
        mean = {k: float(np.mean([s[k] for s in stats])) if stats and k in stats[0] else float("nan") for k in
                ("plans_closing", "medoid_closing", "idm_closing", "demo_closing", "latent_closing",
                 "own_latent_closing", "idm_agrees")}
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
                  "next latents; demo_closing: the demo's own actions; latent_closing: share of plans whose executed latents "
                  "show the fingers closing (a ridge readout of the finger opening fitted on the other held-out demos), "
                  "own_latent_closing: the demo's own latents under that test, idm_agrees: share of plans where the IDM's "
                  "command and that test agree. Means over the held-out demos.")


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
