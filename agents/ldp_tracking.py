"""Is a failing LDP planner short in its planner or in its inverse dynamics? Track held-out demos.

From the first state of a demonstration the planner never saw, three controllers run in the real
simulator, each for as many env steps as the demo took plus a margin:

* ``replay`` executes the demo's recorded actions open loop. It checks that the restored state
  reproduces the demo (the other two rows mean nothing where it does not).
* ``idm`` is LDP with a perfect plan: every ``H_a`` model steps it encodes the current frame and asks
  the IDM for the actions from the current latent to the demo's *own* next ``H_a`` latents (time-indexed:
  model step ``k`` of the episode aims at the demo's frame ``frameskip * (k + 1)``). Its success is
  what the IDM and the latent can do when the plan is right.
* ``ldp`` is the trained planner + IDM, as in :mod:`agents.plan_eval`, from the same start.
* ``nn`` replaces the diffusion planner by retrieval: every ``H_a`` model steps the training frame
  nearest to the current one (in the planner's own conditioning space) is found and its demo's next
  ``H_a`` latents are the plan the IDM tracks (:class:`agents.retrieval.RetrievalAgent`, also a
  ``tcwm plan --planner nn`` planner). Model and training data only, no simulator: a planner.

If ``idm`` succeeds where ``ldp`` fails, the planner's latents are what is short; if ``idm`` fails too,
the IDM (or what the latent holds about the object) is. Nothing here is planning: the demo's future
latents are an oracle, reported as such.

``source=`` makes ``replay`` and ``idm`` follow *another* demo from this demo's start (e.g. the training
demo whose object lies nearest, by the recorded states: :func:`start_label`). It bounds a retrieval
planner: if even the best-matched training demo's actions or latents fail from a held-out start, a
better lookup alone will not succeed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch

from agents.common import split_frameskip
from agents.episode_stats import ReachStats

__all__ = ["CONTROLLERS", "LABELS", "TrackingDemo", "load_demos", "start_label", "track_demo"]

Controller = Literal["replay", "idm", "ldp", "nn"]
CONTROLLERS: tuple[str, ...] = ("replay", "idm", "ldp", "nn")


@dataclass(frozen=True)
class TrackingDemo:
    """One held-out demonstration: its seed, states, frames, proprio and actions (env steps)."""

    index: int
    seed: int
    states: np.ndarray
    rgb: np.ndarray
    proprio: np.ndarray
    actions: np.ndarray


def load_demos(path: str | Path, task: str, episodes: int | None = None,
               successful_only: bool = True) -> list[TrackingDemo]:
    """The first ``episodes`` (successful) demos of a dataset of ``task`` (all of them with ``None``).

    Raises:
        ValueError: the dataset holds another task, or no successful episode.
    """
    from tcwm_gym.data import OfflineDataset

    demos = []
    with OfflineDataset(Path(path)) as ds:
        if ds.task != task:
            raise ValueError(f"dataset {path} holds task {ds.task!r}, not the planner's {task!r}; pass one of {task}")
        for i in range(len(ds)):
            attrs = ds.episode_attrs(i)
            if successful_only and not attrs.get("success", False):
                continue
            ep = ds.episode(i, keys=("states", "rgb", "proprio", "actions"))
            demos.append(TrackingDemo(i, int(attrs["seed"]), np.asarray(ep["states"], np.float64), ep["rgb"],
                                      np.asarray(ep["proprio"], np.float32), np.asarray(ep["actions"], np.float32)))
            if episodes is not None and len(demos) >= episodes:
                break
    if not demos:
        raise ValueError(f"dataset {path} holds no {'successful ' if successful_only else ''}episode to track")
    return demos


LABELS: tuple[str, ...] = ("object", "relative")
"""Start labels: the object's (and handle's) position, or its offset from the gripper."""


def start_label(task: Any, seed: int, state: np.ndarray, label: str = "object") -> np.ndarray:
    """The object's position at ``state`` (restored into ``task``), with its handle's where it has one (Square).

    ``label="relative"`` gives each position's offset from the gripper instead: a demo's delta actions
    replayed from another start move the gripper by the same offsets, so what they reach depends on where
    the object lies relative to the gripper, not in the world.

    Raises:
        ValueError: a task without an object position (robosuite tasks have one).
    """
    if label not in LABELS:
        raise ValueError(f"unknown start label {label!r}; use one of {LABELS}")
    if not hasattr(task, "object_pos"):
        raise ValueError(f"a start label needs an object position; task {type(task).__name__} has none (the "
                         "probe lookup and the best-* controllers need one; use --nn-mode actions)")
    task.reset(seed=int(seed))
    task.set_state(np.asarray(state, np.float64))
    pos = [np.asarray(task.object_pos(), np.float64)[:3]]
    if hasattr(task, "handle_pos"):  # Square's nut is grasped at its handle, which its yaw moves
        pos.append(np.asarray(task.handle_pos(), np.float64)[:3])
    if label == "relative":
        pos = [x - np.asarray(task.eef_pos(), np.float64)[:3] for x in pos]
    return np.concatenate(pos)


def _demo_targets(wm: Any, agent: Any, demo: TrackingDemo) -> torch.Tensor:
    """The demo's planning features at every model step after the first, ``(K, d')``."""
    fs = int(wm.frameskip)
    idx = np.arange(fs, len(demo.rgb), fs)
    feats = []
    for start in range(0, len(idx), 64):  # bounded encoder batches
        chunk = idx[start:start + 64]
        feats.append(agent.features(wm.encode(demo.rgb[chunk], demo.proprio[chunk])))
    return torch.cat(feats) if feats else torch.zeros((0, len(agent.latent_norm.mean)))


def _actions(controller: str, wm: Any, agent: Any, task: Any, demo: TrackingDemo, targets: torch.Tensor | None,
             step: int, retriever: Any = None) -> np.ndarray:
    """The env actions of the next chunk of ``controller`` at env step ``step``."""
    fs, h_a = int(wm.frameskip), int(agent.config.execute)
    if controller == "replay":  # `demo` is the followed one (the source)
        return demo.actions[step:step + fs * h_a]
    z_now = wm.encode(task.render()[None], task.proprio()[None])
    if controller == "ldp":
        # A goal-conditioned planner is given the demo's last frame as its goal image.
        z_goal = wm.encode(demo.rgb[-1:], demo.proprio[-1:]) if agent.config.goal_conditioned else None
        return agent.env_actions(z_now, z_goal)
    if controller == "nn":
        plan = retriever.plan(z_now)
    else:
        k = step // fs
        plan = targets[min(k, len(targets) - 1):k + h_a]
        if len(plan) < h_a:  # past the demo's end: hold its last latent as the target
            plan = torch.cat([plan, targets[-1:].expand(h_a - len(plan), -1)])
    acts = agent.decode_actions(agent.features(z_now[0]), plan)
    return split_frameskip(acts.clamp(-1.0, 1.0), fs)


def track_demo(task: Any, wm: Any, agent: Any, demo: TrackingDemo, controller: Controller, seed: int = 0,
               margin: float = 0.5, retriever: Any = None, source: TrackingDemo | None = None) -> dict[str, Any]:
    """Run ``controller`` from the demo's first state for ``(1 + margin) x`` its length; one result row.

    Args:
        task: the simulator task (reset here with the demo's seed, then set to its first state).
        wm: the world model the planner plans in (with its encoder).
        agent: the :class:`~agents.ldp.LDPAgent`.
        demo: the held-out demonstration.
        controller: ``replay``, ``idm`` or ``ldp`` (module docstring).
        seed: the agent's sampling-noise seed for this episode.
        margin: extra env steps beyond the demo's length, as a fraction of it.
        retriever: :class:`~agents.retrieval.RetrievalAgent` over the planner's training data (``nn`` only).
        source: ``replay`` / ``idm``: the demo whose actions / latents are followed from ``demo``'s start
            (``None``: ``demo`` itself); the budget is then the longer of the two demos' lengths.

    Raises:
        ValueError: an unknown controller, or ``nn`` without a retriever.
    """
    if controller not in CONTROLLERS:
        raise ValueError(f"unknown controller {controller!r}; use one of {CONTROLLERS}")
    if controller == "nn" and retriever is None:
        raise ValueError("the nn controller needs retriever=RetrievalAgent(agent, retrieval_index(...)) of the "
                         "planner's training data")
    task.reset(seed=demo.seed)
    task.set_state(demo.states[0])
    agent.reset(seed=seed)
    follow = demo if source is None else source
    targets = _demo_targets(wm, agent, follow) if controller == "idm" else None
    stats = ReachStats.for_task(task)
    length = max(len(demo.actions), len(follow.actions))
    budget = length if controller == "replay" else int(round(length * (1.0 + margin)))
    # The demo's last state is the goal of tasks whose success test needs one (robosuite ignores it).
    goal = demo.states[-1]
    steps, success = 0, bool(task.is_success(goal))
    at_start = success
    while steps < budget and not success:
        chunk = _actions(controller, wm, agent, task, follow, targets, steps, retriever)
        if len(chunk) == 0:
            break
        for a in chunk[: budget - steps]:
            task.step(np.asarray(a, np.float32))
            steps += 1
            if stats is not None:
                stats.update(task)
            if task.is_success(goal):
                success = True
                break
    final_err = float(np.linalg.norm(np.asarray(task.get_state(), np.float64) - demo.states[-1]))
    return {"episode": demo.index, "demo_seed": demo.seed, "controller": controller, "success": success,
            **({} if source is None else {"source_episode": source.index}),
            "success_at_start": at_start,
            "env_steps": steps, "demo_steps": len(demo.actions), "final_state_error": final_err,
            **({} if stats is None else stats.result())}
