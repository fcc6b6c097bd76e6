"""Register the Gymnasium ids of the nine tasks (run on ``import tcwm_gym``; cheap, no torch).

For each task ``<Name>`` (PointMaze, Wall, PushT, Reacher, Cheetah, Hopper, Lift, Can, Square):

* ``TCWM-<Name>-v0``: latent observations (``TaskEnv`` + ``TCWMObservationWrapper``), kwargs
  ``checkpoint=None, latent="pooled", history=1, image_size=None, ...``; ``gym.make_vec`` on it
  gives the batched ``TCWMVectorObservationWrapper`` (``sub_envs="sync" | "async"``);
* ``TCWM-<Name>-Goal-v0``: the goal-conditioned :class:`TCWMPlanningEnv`;
* ``TCWMTask-<Name>-v0``: the raw ``TaskEnv`` (pixels + proprio) for pixel/state baselines.

Entry points are strings (callables break ``EnvSpec.to_json``) and no ``max_episode_steps`` is
registered: the envs truncate themselves at their ``max_episode_steps`` argument (default the
task's ``spec.max_steps``), so ``gym.make``, ``gym.make_vec`` and direct construction agree.

Example:
    >>> import gymnasium as gym, tcwm_gym
    >>> env = gym.make("TCWMTask-Wall-v0", image_size=32)
    >>> env.observation_space["pixels"].shape
    (32, 32, 3)
"""

from __future__ import annotations

import gymnasium as gym

__all__ = ["ENV_NAMES", "latent_id", "goal_id", "task_id", "register_envs"]

ENV_NAMES: dict[str, str] = {
    "pointmaze": "PointMaze",
    "wall": "Wall",
    "pusht": "PushT",
    "reacher": "Reacher",
    "cheetah": "Cheetah",
    "hopper": "Hopper",
    "lift": "Lift",
    "can": "Can",
    "square": "Square",
}
"""Task id -> the CamelCase name used in env ids."""


def latent_id(task: str) -> str:
    """``"wall"`` -> ``"TCWM-Wall-v0"``."""
    return f"TCWM-{ENV_NAMES[task]}-v0"


def goal_id(task: str) -> str:
    """``"wall"`` -> ``"TCWM-Wall-Goal-v0"``."""
    return f"TCWM-{ENV_NAMES[task]}-Goal-v0"


def task_id(task: str) -> str:
    """``"wall"`` -> ``"TCWMTask-Wall-v0"``."""
    return f"TCWMTask-{ENV_NAMES[task]}-v0"


def register_envs() -> None:
    """Register all ids; ids already registered (e.g. on re-import) are left alone."""
    entries = (
        (latent_id, "tcwm_gym.envs.factory:make_latent_env", "tcwm_gym.envs.factory:make_latent_vec_env_entry"),
        (goal_id, "tcwm_gym.envs.factory:make_planning_env", None),
        (task_id, "tcwm_gym.envs.task_env:TaskEnv", None),
    )
    for task in ENV_NAMES:
        for make_id, entry_point, vector_entry_point in entries:
            env_id = make_id(task)
            if env_id not in gym.registry:
                gym.register(id=env_id, entry_point=entry_point, vector_entry_point=vector_entry_point,
                             kwargs={"task": task})


register_envs()
