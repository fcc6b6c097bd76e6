"""Registry of the nine tasks, imported lazily so that one simulator's import cost
(or absence) never affects the others."""

from __future__ import annotations

import importlib
from typing import Any

from tcwm_gym.tasks.base import Task, TaskSpec

__all__ = ["TASKS", "task_names", "make_task", "task_spec"]

# name -> "module:Class". Modules are imported only when the task is made.
TASKS: dict[str, str] = {
    "pointmaze": "tcwm_gym.tasks.pointmaze:PointMazeTask",
    "wall": "tcwm_gym.tasks.wall:WallTask",
    "pusht": "tcwm_gym.tasks.pusht:PushTTask",
    "reacher": "tcwm_gym.tasks.dmc:ReacherTask",
    "cheetah": "tcwm_gym.tasks.dmc:CheetahTask",
    "hopper": "tcwm_gym.tasks.dmc:HopperTask",
    "lift": "tcwm_gym.tasks.robosuite_tasks:LiftTask",
    "can": "tcwm_gym.tasks.robosuite_tasks:CanTask",
    "square": "tcwm_gym.tasks.robosuite_tasks:SquareTask",
}


def task_names() -> list[str]:
    """Return the registered task ids in canonical order."""
    return list(TASKS)


def _task_class(name: str) -> type[Task]:
    key = name.lower()
    if key not in TASKS:
        raise ValueError(f"unknown task {name!r}; choose one of: {', '.join(TASKS)}")
    module, cls = TASKS[key].split(":")
    return getattr(importlib.import_module(module), cls)


def task_spec(name: str) -> TaskSpec:
    """Return the static :class:`TaskSpec` of a task without building its simulator."""
    return _task_class(name).spec


def make_task(name: str, **kwargs: Any) -> Task:
    """Build a task by id.

    Args:
        name: one of :func:`task_names` (case-insensitive).
        **kwargs: task-specific options (e.g. ``image_size``).

    Raises:
        ValueError: for an unknown task id; the message lists the valid ids.
    """
    return _task_class(name)(**kwargs)
