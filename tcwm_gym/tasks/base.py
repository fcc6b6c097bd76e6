"""The uniform task interface shared by all nine environments.

Every task exposes the same small surface so that data collection, the world model,
the Gymnasium wrappers and the planners never special-case a simulator:

* ``reset(seed)`` / ``step(action)`` with actions normalised to ``[-1, 1]``;
* ``render()`` -> an upright ``uint8`` RGB frame ``(H, W, 3)`` from one fixed camera;
* ``proprio()`` -> the paper's proprioceptive vector (Table A1 dimensions);
* ``get_state()`` / ``set_state()`` -> the full, restorable simulator state;
* ``probe_groups()`` -> named ground-truth groups (proprio / object / goal) for probes;
* ``sample_goal(rng)`` and ``is_success(goal)`` -> the evaluation protocol.

Example:
    >>> from tcwm_gym.tasks import make_task
    >>> task = make_task("wall")
    >>> task.reset(seed=0)
    >>> frame = task.render()
    >>> frame.shape == (task.spec.image_size, task.spec.image_size, 3)
    True
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

__all__ = ["TaskSpec", "StepResult", "Task", "indexed_names"]


@dataclass(frozen=True)
class TaskSpec:
    """Static description of a task: dimensions, camera and data recipe."""

    name: str
    """Short task id used on the CLI (e.g. ``"cheetah"``)."""
    family: str
    """Task family: ``navigation``, ``pushing``, ``manipulation`` or ``dmc``."""
    action_dim: int
    """Dimension of the normalised action in ``[-1, 1]``."""
    proprio_dim: int
    """Dimension of the proprioceptive vector (paper Table A1)."""
    state_dim: int
    """Dimension of the flat, restorable simulator state."""
    image_size: int = 128
    """Side length in pixels of the square RGB frame."""
    camera: str = "default"
    """Name of the one fixed camera frames are rendered from."""
    render_settings: Mapping[str, Any] = field(default_factory=dict)
    """Fixed render options (shadows, reflections, ...) used for data and deployment alike."""
    max_steps: int = 100
    """Default episode length in environment steps when collecting."""
    default_policy: str = "random"
    """Behaviour policy used by ``tcwm collect`` unless ``--policy`` is given."""
    recipe: str = ""
    """One-line description of how the offline dataset is collected."""
    success_threshold: float | None = None
    """Distance threshold of the goal-reaching success test, where one is used."""
    source: str = ""
    """The simulator the task wraps."""
    intrinsic_success: bool = False
    """Whether ``is_success(None)`` is meaningful (the task has its own success test)."""
    proprio_names: tuple[str, ...] = ()
    """Name of each proprio dimension, in order (empty: ``p0, p1, ...``)."""

    def proprio_labels(self) -> tuple[str, ...]:
        """``proprio_names``, or ``p0 .. p{proprio_dim-1}`` where a task gives none."""
        if self.proprio_names:
            return self.proprio_names
        return tuple(f"p{i}" for i in range(self.proprio_dim))


def indexed_names(parts: Sequence[tuple[str, int]]) -> tuple[str, ...]:
    """``[("pos", 2), ("vel", 1)] -> ("pos[0]", "pos[1]", "vel[0]")``: names of a concatenated vector."""
    return tuple(f"{key}[{i}]" for key, n in parts for i in range(n))


@dataclass
class StepResult:
    """What ``Task.step`` returns: reward, termination flag and simulator info."""

    reward: float
    terminated: bool = False
    info: dict[str, Any] = field(default_factory=dict)


class Task(abc.ABC):
    """Abstract base class of the nine tasks.

    Subclasses must set ``spec`` and implement the abstract methods. Constructors are
    cheap and deterministic; the simulator is created lazily on first ``reset`` where
    that is expensive.
    """

    spec: TaskSpec

    # -- episode control ---------------------------------------------------
    @abc.abstractmethod
    def reset(self, seed: int | None = None) -> None:
        """Start a new episode; the same seed gives the same initial state."""

    @abc.abstractmethod
    def step(self, action: np.ndarray) -> StepResult:
        """Apply a normalised action in ``[-1, 1]^action_dim`` for one step."""

    def simulate(self, action: np.ndarray) -> None:
        """Advance the simulator by one :meth:`step` without its reward or info.

        The state afterwards is exactly :meth:`step`'s; planners that roll candidates out
        in the simulator (the oracle, the simulator check) call this, and tasks whose
        ``step`` does costly bookkeeping (Push-T's coverage) override it.
        """
        self.step(action)

    # -- observations ------------------------------------------------------
    @abc.abstractmethod
    def render(self) -> np.ndarray:
        """Return the current upright RGB frame, ``uint8`` ``(H, W, 3)``."""

    @abc.abstractmethod
    def proprio(self) -> np.ndarray:
        """Return the proprioceptive vector, ``float32`` ``(proprio_dim,)``."""

    @abc.abstractmethod
    def get_state(self) -> np.ndarray:
        """Return the full simulator state, ``float64`` ``(state_dim,)``."""

    @abc.abstractmethod
    def set_state(self, state: np.ndarray) -> None:
        """Restore a state previously returned by :meth:`get_state`."""

    def probe_groups(self) -> dict[str, np.ndarray]:
        """Ground-truth variable groups for linear probes (paper Table A2).

        Returns a mapping such as ``{"proprio": ..., "object": ..., "goal": ...}``;
        every value is a ``float32`` vector of fixed length per task.
        """
        return {"proprio": self.proprio()}

    # -- evaluation protocol -------------------------------------------------
    @abc.abstractmethod
    def sample_goal(self, rng: np.random.Generator) -> np.ndarray:
        """Sample a goal *state* (restorable with :meth:`set_state`) for goal reaching."""

    @abc.abstractmethod
    def is_success(self, goal: np.ndarray | None = None) -> bool:
        """Success test of the evaluation protocol on the *current* state.

        Args:
            goal: a goal state from :meth:`sample_goal`; tasks with an intrinsic success
                test (robosuite, Push-T coverage) accept ``None``.
        """

    def close(self) -> None:
        """Release simulator resources."""

    # -- helpers ---------------------------------------------------------------
    def check_action(self, action: np.ndarray) -> np.ndarray:
        """Validate the action shape and clip it to ``[-1, 1]``.

        Raises:
            ValueError: if the action does not have shape ``(action_dim,)``.
        """
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (self.spec.action_dim,):
            raise ValueError(
                f"{self.spec.name}: action must have shape ({self.spec.action_dim},), "
                f"got {np.shape(action)}; pass one normalised action in [-1, 1]"
            )
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{self.spec.name}: action contains NaN/inf: {a}")
        return np.clip(a, -1.0, 1.0)

    def __enter__(self) -> "Task":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
