"""How hard the ``strict`` Push-T goals are: what they ask for, and how often the data's own pusher reaches them.

Usage:
    python -m benchmarks.pusht_goals [--episodes 50] [--checkpoint tcwm_gym/assets/checkpoints/pusht.safetensors]

The episodes are the planning benchmark's strict Push-T episodes (seeds ``99 + k``, drawn by a
:class:`~tcwm_gym.envs.planning_env.TCWMPlanningEnv` on the checkpoint, as ``tcwm plan`` draws
them: the same starts and goals as its rows). A goal is the state 25 env steps of noisy scripted
pushing towards the env's goal zone take the start to; success is DINO-WM's test (the L2 of the
pusher's and the block's positions < 20 px and the block's angle within pi / 9).

Per episode it records what the goal asks for (the block's displacement and turn, the pusher's
displacement) and runs the noisy scripted pusher of :mod:`tcwm_gym.policies.pusht_scripted` (the
policy that drew the goal, with its default noise) from the start for the episode's 200 env steps,
on its own noise stream, testing success after every step:

* ``scripted-zone``: pushing towards the env's goal zone, as when the goal was drawn: the goal's
  own generator with other noise;
* ``scripted-goal``: pushing towards the goal's block pose, a goal-directed expert.

Both read the simulator's true poses every step: they are references for what the goals demand,
not planners (a planner sees images and proprio only). Writes
``benchmarks/results/pusht_goals.{csv,md}``, one row per reference with a 95 % Wilson interval, and
``pusht_goals_runs/episodes.csv``, one line per episode.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from agents.common import stream_seed, wilson_interval
from benchmarks.common import RESULTS, stamp, write_results
from tcwm_gym.atomic import write_text_atomic
from tcwm_gym.evaluation.report import csv_text

__all__ = ["REFERENCES", "goal_demands", "run_reference", "summarise", "main"]

NAME = "pusht_goals"
REFERENCES = ("scripted-zone", "scripted-goal")
_POLICY_STREAM = 0x50555348  # "PUSH": the reference pusher's own noise, never the goal sampler's


def goal_demands(start: np.ndarray, goal: np.ndarray) -> dict[str, Any]:
    """What a goal asks of the start: block displacement (px), block turn (degrees), pusher displacement (px),
    and whether the block already meets the success test's tolerances (only the pusher must move)."""
    from tcwm_gym.tasks.pusht import SUCCESS_ANGLE, SUCCESS_POSITION, angle_diff

    moved, turned = float(np.linalg.norm(goal[2:4] - start[2:4])), angle_diff(goal[4], start[4])
    return {"block_moved_px": moved, "block_turned_deg": float(np.degrees(turned)),
            "pusher_moved_px": float(np.linalg.norm(goal[:2] - start[:2])),
            "block_placed_at_start": bool(moved < SUCCESS_POSITION and turned < SUCCESS_ANGLE)}


def run_reference(task: Any, start: np.ndarray, goal: np.ndarray, reference: str, seed: int,
                  max_steps: int) -> int | None:
    """Run one reference pusher from ``start``; the env step (1-based) at which ``goal`` is first reached, or None.

    Args:
        task: a reset :class:`~tcwm_gym.tasks.pusht.PushTTask`.
        start: the episode's start state.
        goal: the episode's goal state.
        reference: ``scripted-zone`` (towards the env's goal zone) or ``scripted-goal`` (towards ``goal``).
        seed: seed of the pusher's noise.
        max_steps: env steps at most.
    """
    from tcwm_gym.policies.pusht_scripted import PushTScriptedPolicy

    if reference not in REFERENCES:
        raise ValueError(f"unknown reference {reference!r}; use one of {REFERENCES}")
    task.set_state(start)
    task.set_goal(goal if reference == "scripted-goal" else None)
    policy = PushTScriptedPolicy(task="pusht")
    policy.reset(task, np.random.default_rng(seed))
    try:
        for step in range(1, max_steps + 1):
            task.step(policy.act(task))
            if task.is_success(goal):
                return step
        return None
    finally:
        task.set_goal(None)


def summarise(episodes: list[dict[str, Any]], reference: str) -> dict[str, Any]:
    """One table row: a reference's successes with their 95 % Wilson interval and the goals' median demands."""
    n = len(episodes)
    steps = [e[reference] for e in episodes if e[reference] is not None]
    low, high = wilson_interval(len(steps), n)
    return {"reference": reference, "episodes": n, "successes": len(steps), "success_rate": len(steps) / n,
            "ci95_low": low, "ci95_high": high,
            "median_steps_to_goal": float(np.median(steps)) if steps else "",
            "within_25_steps": sum(s <= 25 for s in steps),
            **{f"median_{k}": float(np.median([e[k] for e in episodes]))
               for k in ("block_moved_px", "block_turned_deg", "pusher_moved_px")},
            "block_placed_at_start": sum(e["block_placed_at_start"] for e in episodes)}


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    """Measure the episodes and write the tables; returns the rows."""
    from benchmarks.planning import EPISODE_SEED
    from tcwm_gym.envs.planning_env import TCWMPlanningEnv
    from tcwm_gym.world_model import load_world_model

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", default="tcwm_gym/assets/checkpoints/pusht.safetensors",
                   help="the Push-T checkpoint whose planning env draws the episodes")
    p.add_argument("--episodes", type=int, default=50, help="episodes (seeds 99 + k)")
    p.add_argument("--max-steps", type=int, default=200, help="env steps per reference run (strict's budget)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    wm = load_world_model(args.checkpoint)
    if wm.task != "pusht":
        raise ValueError(f"{args.checkpoint} is a {wm.task} checkpoint; pass a Push-T one")
    env = TCWMPlanningEnv("pusht", wm)
    episodes = []
    for k in tqdm(range(args.episodes), desc="pusht goals", disable=args.no_progress):
        seed = EPISODE_SEED + k
        env.reset(seed=seed)
        task, goal = env.task, env.goal_state
        start = task.get_state()
        ep = {"seed": seed, **goal_demands(start, goal)}
        for i, ref in enumerate(REFERENCES):
            ep[ref] = run_reference(task, start, goal, ref, stream_seed(seed, i, _POLICY_STREAM), args.max_steps)
        episodes.append(ep)
    env.close()
    out = RESULTS / f"{NAME}_runs" / "episodes.csv"
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out, csv_text(episodes))
    meta = stamp(EPISODE_SEED, checkpoint=Path(args.checkpoint).name, episodes=args.episodes, max_steps=args.max_steps,
                 episode_seed=EPISODE_SEED)
    rows = [{**summarise(episodes, ref), **meta} for ref in REFERENCES]
    notes = ("The strict Push-T planning episodes (the same starts and goals as `planning_summary.md`'s rows). "
             "scripted-zone: the noisy scripted pusher that drew the goals, pushing towards the env's goal zone "
             "with its own noise; scripted-goal: the same pusher aimed at the goal's block pose. Both read the "
             "true state (references, not planners). Success at any of the env steps, DINO-WM's test; "
             "median_steps_to_goal over the successes; block_placed_at_start: episodes whose block already "
             "meets the goal (only the pusher must move). Per episode: `pusht_goals_runs/episodes.csv`.")
    write_results(NAME, rows, "Push-T strict goals: what they ask for, and the data's pusher on them", notes)
    return rows


if __name__ == "__main__":
    main()
