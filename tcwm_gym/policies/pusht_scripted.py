"""Behaviour policies for Push-T: a noisy scripted pusher and a scripted/random mixture.

The scripted heuristic works on the task's ground-truth poses (pixels, the env's frame):

1. *Translate* while the block's centre is more than ``pos_tol`` from the target centre:
   the contact point is the block's support point opposite the push direction
   ``u = (target - block) / |.|``, shifted sideways so that the push also turns the block
   towards the target angle.
2. *Rotate* once the block is in place: push one end of the T's bar perpendicular to its
   lever arm, in the direction that reduces the angle error.
3. To reach the pre-contact point behind the block the pusher circles around the block
   whenever the straight path would hit it.

Every target gets Gaussian noise of ``noise`` (normalised action units, so 0.1 is
about 26 px), and moves are capped at ``max_move`` px per step so that pushes stay
controlled. It is crude, but it moves the block towards the goal far more than random
actions do, which is what the offline dataset needs (DINO-WM mixes expert and random).

Example:
    >>> from tcwm_gym.tasks.pusht import PushTTask
    >>> task = PushTTask(image_size=64); task.reset(seed=0)
    >>> policy = PushTScriptedPolicy(task="pusht", noise=0.1)
    >>> policy.reset(task, np.random.default_rng(0))
    >>> policy.act(task).shape
    (2,)
"""

from __future__ import annotations

import numpy as np

from tcwm_gym.policies.base import Policy, RandomPolicy
from tcwm_gym.tasks.base import Task

__all__ = ["PushTScriptedPolicy", "PushTMixedPolicy"]

_RAW = 512.0
_AGENT_RADIUS = 15.0
_BAR_ENDS = np.array([[-60.0, 15.0], [60.0, 15.0]])  # local coordinates of the T's bar ends
_LO, _HI = 5.0 + _AGENT_RADIUS + 2.0, 506.0 - _AGENT_RADIUS - 2.0  # inside the env's walls


def _check_task_name(task: object) -> None:
    name = task if isinstance(task, str) else getattr(getattr(task, "spec", None), "name", None)
    if name != "pusht":
        raise ValueError(f"Push-T policies only work with task 'pusht', got {name!r}")


def _wrap(angle: float) -> float:
    return float((angle + np.pi) % (2 * np.pi) - np.pi)


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-9 else np.array([1.0, 0.0])


def _rotate(v: np.ndarray, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


class PushTScriptedPolicy(Policy):
    """Noisy scripted pushing towards the task's target block pose.

    Args:
        task: the task name; must be ``"pusht"``.
        noise: std of the Gaussian noise on the target, in normalised action units.
        max_move: largest target displacement from the pusher per step, in pixels.
        pos_tol: block-centre distance (px) below which the policy switches to rotating.
        angle_tol: angle error (rad) below which the block counts as placed.
    """

    name = "scripted"

    def __init__(
        self,
        task: str = "pusht",
        noise: float = 0.1,
        max_move: float = 60.0,
        pos_tol: float = 25.0,
        angle_tol: float = 0.15,
    ) -> None:
        _check_task_name(task)
        if noise < 0:
            raise ValueError(f"noise must be >= 0, got {noise}")
        if max_move <= 0:
            raise ValueError(f"max_move must be > 0, got {max_move}")
        self.noise, self.max_move = float(noise), float(max_move)
        self.pos_tol, self.angle_tol = float(pos_tol), float(angle_tol)
        self.margin, self.push_depth, self.lateral_max = 10.0, 25.0, 20.0
        self._rng = np.random.default_rng(0)

    def reset(self, task: Task, rng: np.random.Generator) -> None:
        _check_task_name(task)
        self._rng = rng

    def act(self, task: Task) -> np.ndarray:
        target = self._target(task) + self._rng.normal(0.0, self.noise * _RAW / 2, 2)
        return np.clip(target / (_RAW / 2) - 1.0, -1.0, 1.0).astype(np.float32)

    # -- the heuristic -------------------------------------------------------
    def _target(self, task: Task) -> np.ndarray:
        """Pixel target for the pusher before noise."""
        import shapely.geometry as sg

        agent = task.agent_position()
        centre = task.block_center()
        pose, goal = task.block_pose(), task.target_block_pose()
        to_goal = task.block_center_at(goal) - centre
        angle_err = _wrap(goal[2] - pose[2])
        keypoints = task.block_keypoints()
        block = sg.Polygon(keypoints[:4]).union(sg.Polygon(keypoints[4:]))

        if np.linalg.norm(to_goal) > self.pos_tol:
            push = _unit(to_goal)
            normal = np.array([-push[1], push[0]])
            # Pushing at a lateral offset s along `normal` gives torque -s: steer the angle.
            offset = -np.clip(2.0 * angle_err, -1.0, 1.0) * self.lateral_max
            contact = _back_point(block, centre + normal * offset, push)
            if contact is None:  # the offset line misses the T; the centre line never does
                contact = _back_point(block, centre, push)
        elif abs(angle_err) > self.angle_tol:
            contact, push = self._rotation_contact(agent, centre, pose, np.sign(angle_err), block)
        else:
            return np.clip(agent, _LO, _HI)  # placed: hold still
        if contact is None:
            return np.clip(agent, _LO, _HI)

        # Push while the pusher sits on the push line behind (or at) the contact point;
        # a region rather than a point, so pushing does not flip back to approaching.
        rel = agent - contact
        along = float(rel @ push)
        lateral = abs(float(rel @ np.array([-push[1], push[0]])))
        if lateral < self.margin and -(_AGENT_RADIUS + 3 * self.margin) < along < _AGENT_RADIUS:
            target = contact + push * self.push_depth
        else:
            pre = contact - push * (_AGENT_RADIUS + self.margin)
            target = self._approach(agent, pre, centre, keypoints, block)
        step = target - agent
        dist = float(np.linalg.norm(step))
        if dist > self.max_move:
            target = agent + step * (self.max_move / dist)
        return np.clip(target, _LO, _HI)

    @staticmethod
    def _rotation_contact(
        agent: np.ndarray, centre: np.ndarray, pose: np.ndarray, sign: float, block: object
    ) -> tuple[np.ndarray | None, np.ndarray]:
        """Contact point and push direction that turn the block by ``sign`` (nearer bar end)."""
        best: tuple[float, np.ndarray | None, np.ndarray] | None = None
        for local in _BAR_ENDS:
            end = pose[:2] + _rotate(local, pose[2])
            lever = end - centre
            push = sign * _unit(np.array([-lever[1], lever[0]]))  # lever x push has sign `sign`
            contact = _back_point(block, end, push)
            if contact is None:
                continue
            d = float(np.linalg.norm(agent - (contact - push * (_AGENT_RADIUS + 10.0))))
            if best is None or d < best[0]:
                best = (d, contact, push)
        if best is None:
            return None, np.array([1.0, 0.0])
        return best[1], best[2]

    @staticmethod
    def _approach(
        agent: np.ndarray, pre: np.ndarray, centre: np.ndarray, keypoints: np.ndarray, block: object
    ) -> np.ndarray:
        """Go straight to ``pre`` if the way is clear, else circle around the block."""
        import shapely.geometry as sg

        # Close by, or a path that at most grazes the block (the T's concave corners can put
        # `pre` itself near the block): go straight.
        if np.linalg.norm(pre - agent) < 40.0:
            return pre
        if sg.LineString([agent, pre]).distance(block) > _AGENT_RADIUS - 2.0:
            return pre
        radius = float(np.max(np.linalg.norm(keypoints - centre, axis=1))) + _AGENT_RADIUS + 5.0
        here = np.arctan2(*(agent - centre)[::-1])
        there = np.arctan2(*(pre - centre)[::-1])
        turn = float(np.clip(_wrap(there - here), -0.7, 0.7))  # at most 40 degrees per step
        return centre + radius * np.array([np.cos(here + turn), np.sin(here + turn)])


def _back_point(block: object, through: np.ndarray, push: np.ndarray) -> np.ndarray | None:
    """Where the line through ``through`` along ``push`` first meets the block, seen from
    behind (the boundary point with the smallest coordinate along ``push``); ``None`` if
    the line misses the block."""
    import shapely.geometry as sg

    line = sg.LineString([through - push * 400.0, through + push * 400.0])
    inside = block.intersection(line)  # type: ignore[attr-defined]
    if inside.is_empty:
        return None
    parts = getattr(inside, "geoms", [inside])
    pts = np.array([c for g in parts for c in g.coords], dtype=np.float64)
    return pts[int(np.argmin(pts @ push))]


class PushTMixedPolicy(Policy):
    """Per episode, scripted-with-noise (probability ``p_scripted``) or uniform random.

    The choice is drawn from the episode's rng in :meth:`reset`, so a dataset is
    reproducible; :attr:`choice` names the branch of the current episode.

    Args:
        task: the task name; must be ``"pusht"``.
        noise: target noise of the scripted branch (normalised units).
        p_scripted: probability of the scripted branch.
        random_repeat: how many steps the random branch holds each action.
    """

    name = "mixed"

    def __init__(
        self,
        task: str = "pusht",
        noise: float = 0.1,
        p_scripted: float = 0.5,
        random_repeat: int = 1,
    ) -> None:
        _check_task_name(task)
        if not 0.0 <= p_scripted <= 1.0:
            raise ValueError(f"p_scripted must be in [0, 1], got {p_scripted}")
        self.p_scripted = float(p_scripted)
        self.scripted = PushTScriptedPolicy(task=task, noise=noise)
        self.random = RandomPolicy(repeat=random_repeat)
        self._active: Policy = self.scripted
        self.choice = "scripted"

    def reset(self, task: Task, rng: np.random.Generator) -> None:
        self._active = self.scripted if rng.random() < self.p_scripted else self.random
        self.choice = self._active.name
        self._active.reset(task, rng)

    def act(self, task: Task) -> np.ndarray:
        return self._active.act(task)
