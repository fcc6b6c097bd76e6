"""Per-episode measurements that say *how* a manipulation episode failed, not only that it did.

A goal-reaching row gives one bit per episode. For the robosuite tasks
:class:`ReachStats` also follows the gripper and the object through the executed steps:
how close the grip site came to the object, how far the object was pushed over the table,
how high it was raised, and for how many steps the fingers were closed next to it. A planner
that closes beside the cube and one that shoves it away both fail the same success test,
and need different fixes.

Example:
    >>> stats = ReachStats.for_task(task)          # None for tasks without an object  # doctest: +SKIP
    >>> stats.update(task)                          # after every executed env step     # doctest: +SKIP
    >>> stats.result()["min_eef_object_m"]                                              # doctest: +SKIP
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["ReachStats", "NEAR_M", "CLOSED_OPENING"]

NEAR_M = 0.02
"""Grip site within this distance of the object's centre counts as 'at the object' (metres)."""
CLOSED_OPENING = 0.06
"""Finger separation below this counts as closed (joint units; about 0.08 when open)."""


class ReachStats:
    """Reach / push / lift measurements over one episode's executed steps.

    Args:
        task: a task with ``eef_pos()``, ``object_pos()`` and ``gripper_opening()`` (robosuite),
            in the state the episode starts from.
    """

    KEYS = ("min_eef_object_m", "object_moved_m", "object_raised_m", "closed_near_steps")

    def __init__(self, task: Any) -> None:
        self.start = np.asarray(task.object_pos(), np.float64).copy()
        self.min_dist = float(np.linalg.norm(task.eef_pos() - self.start))
        self.moved = 0.0
        self.raised = 0.0
        self.closed_near = 0

    @classmethod
    def for_task(cls, task: Any) -> "ReachStats | None":
        """Stats for a manipulation task, ``None`` for one without a gripper and an object."""
        if not all(hasattr(task, m) for m in ("eef_pos", "object_pos", "gripper_opening")):
            return None
        return cls(task)

    def update(self, task: Any) -> None:
        """Take the measurements of the task's current state (call after each executed step)."""
        obj = np.asarray(task.object_pos(), np.float64)
        dist = float(np.linalg.norm(np.asarray(task.eef_pos(), np.float64) - obj))
        self.min_dist = min(self.min_dist, dist)
        self.moved = max(self.moved, float(np.linalg.norm(obj[:2] - self.start[:2])))
        self.raised = max(self.raised, float(obj[2] - self.start[2]))
        if dist < NEAR_M and task.gripper_opening() < CLOSED_OPENING:
            self.closed_near += 1

    def result(self) -> dict[str, float | int]:
        """The episode's measurements (metres, and a step count), rounded for the episode table."""
        return {"min_eef_object_m": round(self.min_dist, 4), "object_moved_m": round(self.moved, 4),
                "object_raised_m": round(self.raised, 4), "closed_near_steps": int(self.closed_near)}
