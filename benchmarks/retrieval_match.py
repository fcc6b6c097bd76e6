"""Does the retrieval planner pick the right demo? Object placement of held-out starts vs the chosen demos.

Usage::

    python -m benchmarks.retrieval_match --planner LDP_DIR --checkpoint CKPT --index-data DATA --data OTHER
        [--modes demo actions] [--episodes 50]

The ``demo`` and ``actions`` lookups of :mod:`agents.retrieval` choose, from an episode's first
frame, one training demo to follow. On a manipulation task that demo is only useful if its object
lies where the episode's object lies. For the first frames of held-out demos (another collection
seed; shared episode seeds are refused) this benchmark measures the distance (m, in the table's
plane) between the held-out object and the chosen demo's, beside two references: ``best`` (the demo
with the nearest object: what any lookup could do with these demos) and ``random`` (the mean over
all demos: chance). It also fits ``position_fit``, a ridge map from the same first-frame conditioning to
the object's position (on the indexed demos, leave-one-out strength), and scores it on the held-out
starts: whether the latent holds the object's position at all (the ``probe`` lookup chooses its demo
with that map). Object positions come from the
datasets' recorded states and are used for this check only, never by a planner. Tasks without an
object (Wall, PointMaze) use the agent's position. One kept row per (planner, data, mode):
``results/retrieval_match.{csv,md}``.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import keep_row, kept_rows, stamp, write_results

NAME = "retrieval_match"
MODES = ("demo", "actions", "probe")


def positions(task: Any, demos: list[Any]) -> np.ndarray:
    """Object (or agent) position in the plane at each demo's first state, ``(n, 2)``."""
    out = []
    for d in demos:
        task.reset(seed=d.seed)
        task.set_state(d.states[0])
        out.append(np.asarray(task.object_pos() if hasattr(task, "object_pos") else d.states[0], np.float64)[:2])
    return np.stack(out)


def probe_r2(keys_train: np.ndarray, pos_train: np.ndarray, keys_test: np.ndarray, pos_test: np.ndarray
             ) -> tuple[float, float, float]:
    """A ridge map keys -> position fitted on the training demos; (R², mean error m, strength) on the test ones."""
    import torch

    from agents.retrieval import ridge_fit

    fit = ridge_fit(torch.as_tensor(keys_train), torch.as_tensor(pos_train))
    pred = fit.predict(torch.as_tensor(keys_test)).double().numpy()
    r2 = 1.0 - ((pred - pos_test) ** 2).sum() / ((pos_test - pos_test.mean(0)) ** 2).sum()
    return float(r2), float(np.linalg.norm(pred - pos_test, axis=1).mean()), fit.lam


def run(planner: Path, checkpoint: Path, index_data: Path, data: Path, modes: list[str], episodes: int = 50
        ) -> list[dict[str, Any]]:
    """Score each mode's demo choice on the first ``episodes`` held-out demos; keeps and returns the rows.

    Raises:
        ValueError: ``data`` shares episode seeds with ``index_data``.
    """
    import torch

    from agents.ldp import LDPAgent
    from agents.ldp_tracking import load_demos
    from agents.retrieval import RetrievalAgent, first_object_positions, retrieval_index
    from benchmarks.ldp_heldout import episode_seeds
    from tcwm_gym.tasks import make_task
    from tcwm_gym.world_model import load_world_model

    if shared := episode_seeds(index_data) & episode_seeds(data):
        raise ValueError(f"{data} shares {len(shared)} episode seeds with {index_data}: use demos of another "
                         "collection seed")
    torch.set_num_threads(1)
    wm = load_world_model(checkpoint)
    ldp = LDPAgent.load(planner, wm)
    index = retrieval_index(wm, ldp, index_data)
    task = make_task(wm.task, image_size=int(wm.header.get("image_size", 128)))
    try:
        train = load_demos(index_data, wm.task, successful_only=False)
        train = [d for d, keep in zip(train, _indexed(index_data)) if keep]
        held = load_demos(data, wm.task, episodes, successful_only=False)
        p_train, p_held = positions(task, train), positions(task, held)
        labels = first_object_positions(task, index_data) if "probe" in modes else None
    finally:
        task.close()
    z_held = [wm.encode(d.rgb[:1], d.proprio[:1]) for d in held]
    dist = np.linalg.norm(p_held[:, None] - p_train[None], axis=-1)  # (held, train)
    base = {"task": wm.task, "planner": planner.name, "index_data": index_data.name, "data": data.name,
            "demos": len(train), "episodes": len(held)}
    common = stamp(0, planner=str(planner), checkpoint=str(checkpoint), index_data=str(index_data), data=str(data))
    rows = [{**base, "mode": "best", "object_m_mean": dist.min(1).mean(), "object_m_median": np.median(dist.min(1))},
            {**base, "mode": "random", "object_m_mean": dist.mean(), "object_m_median": np.median(dist.mean(1))}]
    for mode in modes:
        agent = RetrievalAgent(ldp, index, mode=mode, labels=labels)
        chosen = []
        for z in z_held:
            agent.reset(seed=0)
            agent.nearest(z)
            chosen.append(agent.demo)
        d = dist[np.arange(len(held)), chosen]
        extra = {} if agent.ridge is None else {"ridge_lam": agent.ridge["lam"], "ridge_loo_mse": agent.ridge["loo_mse"]}
        rows.append({**base, "mode": mode, "object_m_mean": d.mean(), "object_m_median": np.median(d),
                     "same_as_best": float(np.mean(np.asarray(chosen) == dist.argmin(1))), **extra})
    keys_train = agent_keys(ldp, index, [wm.encode(d.rgb[:1], d.proprio[:1]) for d in train])
    r2, err, lam = probe_r2(keys_train, p_train, agent_keys(ldp, index, z_held), p_held)
    rows.append({**base, "mode": "position_fit", "object_m_mean": err, "probe_r2": r2, "ridge_lam": lam})
    for r in rows:
        r.update(common)
        keep_row(NAME, f"{planner.name}-{data.stem}-{r['mode']}", r)
    return rows


def agent_keys(ldp: Any, index: Any, zs: list[Any]) -> np.ndarray:
    """The planner's conditioning rows of single latents, as the lookup sees them ``(n, D)``."""
    from agents.common import as_single

    return np.stack([ldp.condition(as_single(z)).float().cpu().numpy() for z in zs]).astype(np.float64)


def _indexed(path: Path) -> list[bool]:
    """Which episodes of ``path`` the retrieval index holds (its successful ones, or all if none records success)."""
    from agents.ldp_data import select_episodes
    from tcwm_gym.data import OfflineDataset

    with OfflineDataset(path) as ds:
        idx, _ = select_episodes(ds)
        n = len(ds)
    keep = np.zeros(n, dtype=bool)
    keep[idx] = True
    return keep.tolist()


def write_tables() -> None:
    """``retrieval_match.{csv,md}`` from every kept row."""
    write_results(NAME, kept_rows(NAME), "Retrieval planner: the chosen demo's object against the held-out start's",
                  notes="object_m: distance in the plane between the held-out start's object and the chosen training "
                        "demo's, at their first states. best: the demo with the nearest object (the floor for these "
                        "demos); random: the mean over all demos (chance); demo / actions / probe: agents.retrieval's "
                        "lookups; position_fit: a ridge map from the first-frame conditioning to the object position, fitted on the "
                        "indexed demos and scored on the held-out starts (its error and R²). Positions come from the "
                        "recorded states, for this check only.",
                  columns=["task", "planner", "index_data", "data", "demos", "episodes", "mode", "object_m_mean",
                           "object_m_median", "same_as_best", "probe_r2", "ridge_lam", "ridge_loo_mse", "machine",
                           "load1", "seed", "commit", "settings"])


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--planner", required=True, help="trained LDP folder (its IDM and conditioning)")
    p.add_argument("--checkpoint", required=True, help="its world model's checkpoint")
    p.add_argument("--index-data", required=True, help="the demos retrieved from (the planner's training data)")
    p.add_argument("--data", required=True, help="held-out demos (another collection --seed)")
    p.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES)
    p.add_argument("--episodes", type=int, default=50, help="held-out starts scored")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    for path in (args.planner, args.checkpoint, args.index_data, args.data):
        if not Path(path).exists():
            raise SystemExit(f"{path} does not exist; check --planner / --checkpoint / --index-data / --data")
    run(Path(args.planner), Path(args.checkpoint), Path(args.index_data), Path(args.data), args.modes, args.episodes)
    write_tables()


if __name__ == "__main__":
    main()
