"""Wall: a dot navigating between two rooms through a door (after DINO-WM's DotWall).

Our own pure-numpy implementation (no torch, no pygame). The world is a square canvas
with coordinates ``0..64`` (x to the right, y *up*), enclosed by border walls, split in
two rooms by a vertical wall at ``x = 32`` with one fixed door (the "fixed wall"
dataset of DINO-WM). The agent is a disc of radius :data:`DOT_RADIUS`; an action
``a in [-1, 1]^2`` is a velocity, ``MAX_SPEED * a`` units per step.

Collisions are exact for the disc's centre against the wall and border rectangles
grown by the radius (a Minkowski sum with square corners): a step moves the dot up to
its first contact, then slides along the face it hit, so the dot can only change
rooms through the door.

State and proprio are both ``(x, y, vx, vy)`` where ``(vx, vy)`` is the displacement
actually travelled in the last step (after collisions), in units per step.

Example:
    >>> task = WallTask(image_size=64)
    >>> task.reset(seed=0)
    >>> task.render().shape
    (64, 64, 3)
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from tcwm_gym.tasks.base import StepResult, Task, TaskSpec

__all__ = ["WallTask", "CANVAS", "WALL_X", "DOOR_Y", "DOT_RADIUS", "MAX_SPEED", "DINOWM_MARGIN"]

CANVAS = 64.0
"""Side length of the square world in internal units."""
BORDER = 3.0
"""Thickness of the border walls; the free area is ``[BORDER, CANVAS - BORDER]``."""
WALL_X = 32.0
"""x coordinate of the centre line of the dividing wall."""
WALL_HALF_WIDTH = 1.5
"""Half thickness of the dividing wall."""
DOOR_Y = (24.0, 36.0)
"""y span of the door in the dividing wall (fixed)."""
DOT_RADIUS = 2.0
"""Radius of the agent disc."""
MAX_SPEED = 2.0
"""Distance travelled per step at full action."""
SUCCESS_DISTANCE = 4.5
"""DINO-WM's success threshold (internal units)."""
DINOWM_MARGIN = 3.4
"""Clearance of DINO-WM's start/goal sampler: 2 x its dot std (1.7) from every surface the dot's
centre stops at (its ``generate_random_state``: ``padding`` from the wall faces, ``border_padding``
from the borders). Its dot is a point that stops at a face; this one stops a radius before it."""

_BACKGROUND = np.array([235, 235, 235], dtype=np.float32)
_WALL_COLOUR = np.array([60, 60, 60], dtype=np.float32)
_DOT_COLOUR = np.array([220, 40, 40], dtype=np.float32)

_LO = BORDER + DOT_RADIUS  # lowest coordinate the dot's centre may reach
_HI = CANVAS - BORDER - DOT_RADIUS
# Obstacles for the dot's centre: the two wall pieces grown by the radius, as
# (xmin, xmax, ymin, ymax). The border is handled by clipping to [_LO, _HI].
_OBSTACLES = (
    (WALL_X - WALL_HALF_WIDTH - DOT_RADIUS, WALL_X + WALL_HALF_WIDTH + DOT_RADIUS,
     -np.inf, DOOR_Y[0] + DOT_RADIUS),
    (WALL_X - WALL_HALF_WIDTH - DOT_RADIUS, WALL_X + WALL_HALF_WIDTH + DOT_RADIUS,
     DOOR_Y[1] - DOT_RADIUS, np.inf),
)
# x range of the dot's centre in each room (left, right).
_ROOM_X = (
    (_LO, WALL_X - WALL_HALF_WIDTH - DOT_RADIUS),
    (WALL_X + WALL_HALF_WIDTH + DOT_RADIUS, _HI),
)


def _first_hit(p: np.ndarray, d: np.ndarray) -> tuple[float, int, tuple] | None:
    """Earliest entry time ``t in [0, 1]`` of ``p + t d`` into an obstacle, its axis and box.

    Points on a face count as outside, so a dot resting against the wall can slide along it.
    """
    best: tuple[float, int, tuple] | None = None
    for box in _OBSTACLES:
        t_in, t_out, axis = -np.inf, np.inf, -1
        for k in range(2):
            lo, hi = box[2 * k], box[2 * k + 1]
            if d[k] == 0.0:
                if not lo < p[k] < hi:
                    break
                continue
            t1, t2 = (lo - p[k]) / d[k], (hi - p[k]) / d[k]
            t_near, t_far = min(t1, t2), max(t1, t2)
            if t_near > t_in:
                t_in, axis = t_near, k
            t_out = min(t_out, t_far)
        else:
            # Entering requires a proper overlap of the slabs within this step; starting
            # inside (t_in < 0) lets the dot move out instead of trapping it.
            if axis >= 0 and 0.0 <= t_in <= 1.0 and t_in < t_out:
                if best is None or t_in < best[0]:
                    best = (t_in, axis, box)
    return best


def _move(p: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Move the dot's centre by ``d`` with wall collisions and sliding; returns the new centre."""
    p, d = p.astype(np.float64).copy(), d.astype(np.float64).copy()
    for _ in range(3):  # hit, slide, possibly hit a second face; never more
        hit = _first_hit(p, d)
        if hit is None:
            p = p + d
            break
        t, axis, box = hit
        p = p + t * d
        # Snap exactly onto the face so rounding can never leave the centre inside.
        p[axis] = box[2 * axis] if d[axis] > 0 else box[2 * axis + 1]
        d = d * (1.0 - t)
        d[axis] = 0.0
    return np.clip(p, _LO, _HI)


class WallTask(Task):
    """Two-room navigation with a fixed wall and door (DINO-WM's Wall).

    Args:
        image_size: side length of the rendered square frame in pixels.
        contact: how a step that meets a wall ends: ``slide`` (exact disc collisions, sliding along
            the face; the shipped data's) or ``dinowm`` (DINO-WM's stop-and-push-back rule,
            :mod:`tcwm_gym.tasks.wall_contact`). Data, models and plans must agree on it.
    """

    spec = TaskSpec(
        name="wall",
        family="navigation",
        action_dim=2,
        proprio_dim=4,
        proprio_names=("x", "y", "vx", "vy"),
        state_dim=4,
        image_size=128,
        camera="topdown_orthographic",
        render_settings={
            "canvas": CANVAS,
            "background": [235, 235, 235],  # lists, not tuples: they survive a JSON round trip
            "wall": [60, 60, 60],
            "dot": [220, 40, 40],
            "antialias": "disc edge coverage",
        },
        max_steps=50,
        default_policy="random",
        recipe="uniform random velocities (held a few steps) from a random start in either room",
        success_threshold=SUCCESS_DISTANCE,
        source="tcwm-gym numpy DotWall (after DINO-WM wall, fixed wall and door)",
    )

    def __init__(self, image_size: int = 128, contact: str = "slide") -> None:
        from tcwm_gym.tasks.wall_contact import CONTACTS, dinowm_move  # imports this module's geometry

        if image_size < 16:
            raise ValueError(f"image_size must be >= 16, got {image_size}")
        if contact not in CONTACTS:
            raise ValueError(f"wall: contact must be one of {CONTACTS} (slide = this task's, dinowm = "
                             f"DINO-WM's DotWall), got {contact!r}")
        self.contact = contact
        self._move = _move if contact == "slide" else dinowm_move
        source = type(self).spec.source + ("" if contact == "slide" else ", DINO-WM's contact rule")
        self.spec = replace(type(self).spec, image_size=image_size, source=source)
        self._rng = np.random.default_rng()
        self._pos = np.array([16.0, 32.0])
        self._vel = np.zeros(2)
        self._goal: np.ndarray | None = None
        self._background = self._draw_background(image_size)

    # -- episode control ---------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        room = int(self._rng.integers(2))
        self._pos = self._sample_in_room(room, self._rng)
        self._vel = np.zeros(2)

    def step(self, action: np.ndarray) -> StepResult:
        a = self.check_action(action)
        new = self._move(self._pos, a * MAX_SPEED)
        self._vel = new - self._pos
        self._pos = new
        reward = 0.0
        if self._goal is not None:
            reward = float(self.is_success(self._goal))
        return StepResult(reward=reward, info={"room": self.room(self._pos)})

    # -- observations ------------------------------------------------------
    def render(self) -> np.ndarray:
        img = self._background.copy()
        n = self.spec.image_size
        scale = n / CANVAS
        r_px = DOT_RADIUS * scale
        cx, cy = self._pos[0] * scale, (CANVAS - self._pos[1]) * scale  # pixel units
        j0, j1 = max(int(cx - r_px - 1), 0), min(int(cx + r_px + 2), n)
        i0, i1 = max(int(cy - r_px - 1), 0), min(int(cy + r_px + 2), n)
        jj = np.arange(j0, j1) + 0.5
        ii = np.arange(i0, i1) + 0.5
        dist = np.sqrt((ii[:, None] - cy) ** 2 + (jj[None, :] - cx) ** 2)
        # Approximate pixel coverage of the disc: smooth edges make sub-pixel motion visible.
        alpha = np.clip(r_px + 0.5 - dist, 0.0, 1.0)[..., None]
        patch = img[i0:i1, j0:j1].astype(np.float32)
        img[i0:i1, j0:j1] = np.rint(patch * (1.0 - alpha) + _DOT_COLOUR * alpha).astype(np.uint8)
        return img

    def proprio(self) -> np.ndarray:
        return np.concatenate([self._pos, self._vel]).astype(np.float32)

    def get_state(self) -> np.ndarray:
        return np.concatenate([self._pos, self._vel]).astype(np.float64)

    def set_state(self, state: np.ndarray) -> None:
        s = np.asarray(state, dtype=np.float64).reshape(-1)
        if s.shape != (4,):
            raise ValueError(
                f"wall: state must have shape (4,) = (x, y, vx, vy), got {np.shape(state)}"
            )
        self._pos = np.clip(s[:2], _LO, _HI)
        self._vel = s[2:].copy()

    def probe_groups(self) -> dict[str, np.ndarray]:
        goal = np.zeros(2) if self._goal is None else self._goal[:2]
        return {"proprio": self.proprio(), "goal": goal.astype(np.float32)}

    # -- evaluation protocol -------------------------------------------------
    def set_goal(self, goal: np.ndarray | None) -> None:
        """Make ``goal`` the active goal (reward, ``probe_groups()["goal"]``, ``is_success()``)."""
        self._goal = None if goal is None else self._check_goal(goal)

    def sample_goal(self, rng: np.random.Generator) -> np.ndarray:
        """A goal state uniformly in the room opposite the dot's current room.

        Does not change the task; pass the result to :meth:`set_goal` to activate it.
        """
        room = 1 - self.room(self._pos)
        return np.concatenate([self._sample_in_room(room, rng), np.zeros(2)])

    @staticmethod
    def sample_start_goal(rng: np.random.Generator, margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """A start and a goal state at rest, in opposite rooms (which room starts: a fair coin).

        ``margin`` keeps both at least that far from every surface the dot's centre stops at
        (walls and borders); :data:`DINOWM_MARGIN` gives DINO-WM's sampler, 0 the whole room as
        :meth:`reset` and :meth:`sample_goal` draw. Does not change the task.

        Raises:
            ValueError: a negative margin, or one that leaves no room to sample in.
        """
        m = float(margin)
        width = min(hi - lo for lo, hi in _ROOM_X)
        if not 0.0 <= m < width / 2:
            raise ValueError(f"wall: margin must be in [0, {width / 2:g}) units, got {margin}")
        room = int(rng.integers(2))
        start, goal = (np.concatenate([WallTask._sample_in_room(r, rng, m), np.zeros(2)]) for r in (room, 1 - room))
        return start, goal

    def is_success(self, goal: np.ndarray | None = None) -> bool:
        if goal is None:
            if self._goal is None:
                raise ValueError("wall: is_success needs a goal; pass one or call set_goal() first")
            goal = self._goal
        g = self._check_goal(goal)
        return bool(np.linalg.norm(self._pos - g[:2]) < SUCCESS_DISTANCE)

    # -- helpers ---------------------------------------------------------------
    @staticmethod
    def room(xy: np.ndarray) -> int:
        """0 for the left room, 1 for the right room."""
        return int(xy[0] > WALL_X)

    @staticmethod
    def _sample_in_room(room: int, rng: np.random.Generator, margin: float = 0.0) -> np.ndarray:
        x_lo, x_hi = _ROOM_X[room]
        return np.array([rng.uniform(x_lo + margin, x_hi - margin), rng.uniform(_LO + margin, _HI - margin)])

    @staticmethod
    def _check_goal(goal: np.ndarray) -> np.ndarray:
        g = np.asarray(goal, dtype=np.float64).reshape(-1)
        if g.shape not in ((2,), (4,)):
            raise ValueError(f"wall: goal must be a state (4,) or an xy (2,), got {np.shape(goal)}")
        return g

    @staticmethod
    def _draw_background(n: int) -> np.ndarray:
        """Rasterise the static walls once (pixel centre inside a wall -> wall colour)."""
        centres = (np.arange(n) + 0.5) * (CANVAS / n)
        x = centres[None, :]
        y = CANVAS - centres[:, None]
        border = (x < BORDER) | (x > CANVAS - BORDER) | (y < BORDER) | (y > CANVAS - BORDER)
        wall = (np.abs(x - WALL_X) < WALL_HALF_WIDTH) & ((y < DOOR_Y[0]) | (y > DOOR_Y[1]))
        mask = (border | wall)[..., None]
        img = np.where(mask, _WALL_COLOUR, _BACKGROUND)
        return img.astype(np.uint8)
