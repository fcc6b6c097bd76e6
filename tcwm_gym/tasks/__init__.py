"""The nine tasks of the paper behind one uniform interface."""

from tcwm_gym.tasks.base import StepResult, Task, TaskSpec
from tcwm_gym.tasks.registry import TASKS, make_task, task_names, task_spec

__all__ = ["Task", "TaskSpec", "StepResult", "TASKS", "make_task", "task_names", "task_spec"]
