"""Where does a failing LDP planner fail? Replay, IDM-tracking and LDP from held-out demos' starts.

Usage::

    python -m benchmarks.ldp_tracking --planner runs/shipped/can/tcwm-s0/ldp-... \\
        --checkpoint runs/shipped/can/tcwm-s0/best.safetensors --data runs/ldp_data/can_s1.h5 --episodes 50

For each controller of :mod:`agents.ldp_tracking` (``replay``: the demo's own actions; ``idm``: the
IDM aimed at the demo's own future latents, an oracle plan; ``ldp``: planner + IDM; ``nn``: the IDM
aimed at the future latents of the nearest training frame of ``--index-data``; ``best-replay`` /
``best-idm``: ``replay`` / ``idm`` of the ``--index-data`` demo whose object (and handle) lies nearest to
the held-out start's, by the recorded states, an oracle lookup that bounds retrieval) it runs the first
``--episodes`` successful demos of ``--data`` (demos the planner never saw: another collection seed)
in the real simulator and keeps one row per (planner, dataset, controller) with a 95 % Wilson interval
in ``results/ldp_tracking_runs/``; episodes are appended to ``<key>.partial.jsonl`` as they finish, so
a killed run resumes. ``ldp_tracking.{csv,md}`` is rebuilt from all kept rows.
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path
from typing import Any, Callable

import numpy as np

from benchmarks import common
from benchmarks.common import keep_row, kept_row, kept_rows, stamp, write_results
from benchmarks.planning_ldp import ldp_used

__all__ = ["run", "main"]

log = logging.getLogger(__name__)
NAME = "ldp_tracking"
INDEXED = ("nn", "best-replay", "best-idm")
"""Controllers that look up ``--index-data`` (their rows carry its name)."""


def _partial(key: str) -> Path:
    return common.RESULTS / f"{NAME}_runs" / f"{key}.partial.jsonl"


def _done(path: Path, episodes: int) -> list[dict[str, Any]]:
    """Episodes already finished by an interrupted run (a torn last line is dropped)."""
    if not path.exists():
        return []
    rows = []
    for line in path.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            break
    return rows[:episodes]


def _row(task: str, planner: Path, data: Path, controller: str, eps: list[dict[str, Any]], used: dict[str, Any],
         seed: int, margin: float, checkpoint: Path, index_data: Path | None = None) -> dict[str, Any]:
    from agents.common import wilson_interval

    n, k = len(eps), sum(bool(e["success"]) for e in eps)
    lo, hi = wilson_interval(k, n)
    mean = lambda key: float(np.mean([e[key] for e in eps])) if eps and key in eps[0] else ""  # noqa: E731
    return {"task": task, "planner": planner.name, "condition": used["condition"], "demos": used["demos"],
            "execute": used.get("execute", ""), "controller": controller, "dataset": data.name, "episodes": n,
            "successes": k, "success_rate": k / max(1, n), "ci95_low": lo, "ci95_high": hi,
            "env_steps_mean": mean("env_steps"), "demo_steps_mean": mean("demo_steps"),
            "final_state_error_mean": mean("final_state_error"), "min_eef_object_m_mean": mean("min_eef_object_m"),
            "object_raised_m_mean": mean("object_raised_m"),
            "index_data": "" if index_data is None else index_data.name,
            **stamp(seed, planner=str(planner), checkpoint=str(checkpoint), dataset=str(data), margin=margin,
                    **({} if index_data is None else {"index_data": str(index_data)}))}


def run(planner: Path, checkpoint: Path, data: Path, controllers: list[str], episodes: int = 50, seed: int = 0,
        margin: float = 0.5, execute: int | None = None, successful_only: bool = True,
        index_data: Path | None = None, progress: bool = True,
        label: Callable[[Any, int, np.ndarray], np.ndarray] | None = None,
        start: str = "object") -> list[dict[str, Any]]:
    """One kept row per controller; resumes from the partial episode files.

    ``successful_only=False`` also tracks failed episodes (e.g. of a task without intrinsic success);
    ``index_data`` is the training dataset the ``nn`` and ``best-*`` controllers retrieve from; ``label`` the
    start label ``best-*`` match by (:func:`best_sources`), ``start`` its kind (``object`` or ``relative``: the
    offset from the gripper; rows ``best-*-rel``).

    Raises:
        ValueError: ``nn`` without ``index_data``, or ``index_data`` sharing episodes with ``data``.
    """
    from tqdm import tqdm

    from agents.ldp import LDPAgent
    from agents.ldp_tracking import load_demos, track_demo
    from agents.retrieval import RetrievalAgent, retrieval_index
    from agents.common import stream_seed
    from tcwm_gym.tasks import make_task
    from tcwm_gym.world_model import load_world_model

    wm = load_world_model(checkpoint)
    agent = LDPAgent.load(planner, wm, execute=execute)
    used = dict(ldp_used(planner), execute=agent.config.execute)
    demos = load_demos(data, wm.task, episodes, successful_only=successful_only)
    if len(demos) < episodes:
        log.warning("%s holds only %d successful demos; tracking those", data, len(demos))
    retriever, indexed = None, [c for c in controllers if c in INDEXED]
    if indexed:
        if index_data is None:
            raise ValueError(f"the {indexed[0]} controller retrieves from the planner's training data: pass "
                             "--index-data PATH")
        from benchmarks.ldp_heldout import episode_seeds

        if shared := episode_seeds(index_data) & episode_seeds(data):
            raise ValueError(f"{data} shares {len(shared)} episode seeds with --index-data {index_data}: "
                             "track demos of another collection seed")
    if "nn" in controllers:
        retriever = RetrievalAgent(agent, retrieval_index(wm, agent, index_data))
    task = make_task(wm.task, image_size=int(wm.header.get("image_size", 128)))
    rows = []
    try:
        sources = best_sources(task, demos, index_data, successful_only, label, start) \
            if any(c.startswith("best-") for c in controllers) else {}
        for controller in controllers:
            name = f"{controller}-rel" if controller.startswith("best-") and start == "relative" else controller
            tag = f"{name}-{index_data.stem}" if controller in INDEXED else controller
            key = f"{planner.name}-{data.stem}-{tag}-x{agent.config.execute}-s{seed}"
            if (row := kept_row(NAME, key)) is not None and row["episodes"] >= len(demos):
                rows.append(row)
                continue
            part = _partial(key)
            part.parent.mkdir(parents=True, exist_ok=True)
            eps = _done(part, len(demos))
            with part.open("a") as fh:
                for demo in tqdm(demos[len(eps):], desc=f"{wm.task} {controller}", disable=not progress,
                                 initial=len(eps), total=len(demos)):
                    eps.append(track_demo(task, wm, agent, demo, controller.removeprefix("best-"),
                                          seed=stream_seed(demo.seed, seed), margin=margin, retriever=retriever,
                                          source=sources.get(demo.index) if controller.startswith("best-") else None))
                    fh.write(json.dumps(eps[-1]) + "\n")
                    fh.flush()
            row = _row(wm.task, planner, data, name, eps, used, seed, margin, checkpoint,
                       index_data if controller in INDEXED else None)
            keep_row(NAME, key, row)
            log.info("%s %s: %d / %d", wm.task, controller, row["successes"], row["episodes"])
            rows.append(row)
    finally:
        task.close()
    return rows


def best_sources(task: Any, demos: list[Any], index_data: Path, successful_only: bool = True,
                 label: Callable[[Any, int, np.ndarray], np.ndarray] | None = None,
                 start: str = "object") -> dict[int, Any]:
    """Held-out demo index -> the ``index_data`` demo whose start label is nearest to its own.

    ``label(task, seed, state)`` defaults to :func:`agents.ldp_tracking.start_label` of kind ``start`` (the
    object's position, and its handle's where the task has one, or their offsets from the gripper, read from the
    recorded states).
    """
    from agents.ldp_tracking import load_demos, start_label

    if label is None:
        def label(task: Any, seed: int, state: np.ndarray) -> np.ndarray:
            return start_label(task, seed, state, start)
    train = load_demos(index_data, task.spec.name, successful_only=successful_only)
    labels = np.stack([label(task, d.seed, d.states[0]) for d in train])
    out = {}
    for demo in demos:
        own = label(task, demo.seed, demo.states[0])
        out[demo.index] = train[int(np.argmin(((labels - own) ** 2).sum(axis=1)))]
    return out


def write_tables() -> None:
    """``ldp_tracking.{csv,md}`` from every kept row."""
    write_results(NAME, kept_rows(NAME), "LDP from held-out demos' first states: replay, IDM on the demo's latents, LDP",
                  notes="replay: the demo's recorded actions open loop (does the restored state reproduce the demo?); "
                        "idm: the planner's IDM aimed at the demo's own next H_a latents every H_a model steps (an "
                        "oracle plan, not a planner); ldp: the trained planner + IDM; nn: the IDM aimed at the next "
                        "H_a latents of the nearest training frame of index_data (retrieval, model and data only); "
                        "best-replay / best-idm: replay / idm of the index_data demo whose object (and handle) starts "
                        "nearest (-rel: nearest relative to the gripper), an oracle lookup that bounds retrieval. "
                        "Budget: the demo's length (replay) or (1 + margin) x it. 95 % Wilson intervals.")


def main(argv: list[str] | None = None) -> None:
    from agents.ldp_tracking import CONTROLLERS

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--planner", required=True, help="trained LDP folder (ldp.pt / ldp.json)")
    p.add_argument("--checkpoint", required=True, help="its world model's checkpoint")
    p.add_argument("--data", required=True, help="held-out demos (a collection with another --seed)")
    p.add_argument("--controllers", nargs="+", default=list(CONTROLLERS), choices=[*CONTROLLERS, *INDEXED[1:]],
                   help="replay, idm, ldp, nn (default: these four); best-replay / best-idm follow the nearest "
                        "--index-data demo by recorded object position")
    p.add_argument("--episodes", type=int, default=50, help="demos tracked per controller")
    p.add_argument("--execute", type=int, default=None, help="model steps per plan H_a (default: the planner's)")
    p.add_argument("--margin", type=float, default=0.5, help="extra env steps beyond a demo's length (fraction)")
    p.add_argument("--seed", type=int, default=0, help="the agent's noise stream")
    p.add_argument("--index-data", default=None,
                   help="the planner's training dataset, retrieved from by `nn` and `best-*`")
    p.add_argument("--label", choices=["object", "relative"], default="object",
                   help="best-*: match the object's start position, or its offset from the gripper (rows best-*-rel)")
    p.add_argument("--all-episodes", action="store_true", help="track failed episodes too (default: successes only)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    for path in (args.planner, args.checkpoint, args.data):
        if not Path(path).exists():
            raise SystemExit(f"{path} does not exist; check --planner / --checkpoint / --data")
    run(Path(args.planner), Path(args.checkpoint), Path(args.data), args.controllers, args.episodes, args.seed,
        args.margin, args.execute,
        successful_only=not args.all_episodes, index_data=None if args.index_data is None else Path(args.index_data),
        progress=not args.no_progress, start=args.label)
    write_tables()


if __name__ == "__main__":
    main()
