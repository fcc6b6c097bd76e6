"""Wall contact rules: how a step that meets a wall or border ends.

:class:`~tcwm_gym.tasks.wall.WallTask` moves its dot with one of two rules, chosen by its
``contact`` option:

* ``slide`` (the default, :func:`tcwm_gym.tasks.wall._move`): exact collisions of the disc's
  centre with the grown wall rectangles; the dot stops at its first contact and slides along
  the face it hit with the rest of the step.
* ``dinowm`` (:func:`dinowm_move`): DINO-WM's DotWall rule, mapped to this geometry. DINO-WM's
  dot is a point that moves in straight steps; a step whose segment crosses a wall face, a
  border, or the top or bottom edge of the door's opening ends at the crossing point, pushed
  back by a fixed 0.5 units per axis: away from the surface it crossed, and by +0.5 along the
  other axis (its sign is fixed, it does not follow the motion). No sliding. The dot passes
  the dividing wall only where the crossing lies inside the door's span.

The ``dinowm`` rule exists to measure whether the contact model explains a planning gap to
DINO-WM's published numbers (the oracle planner on both rules, ``tcwm plan --contact``); the
shipped Wall data and models use ``slide``. Surfaces are where this disc's centre stops
(the faces grown by its radius), so a point dot there touches what the disc touches here.

Example:
    >>> import numpy as np
    >>> dinowm_move(np.array([20.0, 10.0]), np.array([10.0, 2.0])).round(2).tolist()
    [28.0, 12.2]
"""

from __future__ import annotations

import numpy as np

from tcwm_gym.tasks.wall import _HI, _LO, DOOR_Y, DOT_RADIUS, WALL_HALF_WIDTH, WALL_X

__all__ = ["CONTACTS", "PUSHBACK", "dinowm_move"]

CONTACTS: tuple[str, ...] = ("slide", "dinowm")
"""Contact rules :class:`~tcwm_gym.tasks.wall.WallTask` accepts."""
PUSHBACK = 0.5
"""DINO-WM's fixed displacement per axis after a contact (its ``intersect + noise``, noise = 0.5)."""
_INSET = 0.3
"""DINO-WM's inset from a bound that the pushback would reach."""

_FACE_L = WALL_X - WALL_HALF_WIDTH - DOT_RADIUS  # the left room's side of the dividing wall
_FACE_R = WALL_X + WALL_HALF_WIDTH + DOT_RADIUS
_DOOR = (DOOR_Y[0] + DOT_RADIUS, DOOR_Y[1] - DOT_RADIUS)  # y span the centre passes the wall in


def _crossing(p: np.ndarray, q: np.ndarray, axis: int, at: float) -> np.ndarray | None:
    """Where the segment ``p -> q`` meets the line ``coord[axis] = at`` (touching counts), or ``None``."""
    if q[axis] == p[axis] or (p[axis] - at) * (q[axis] - at) > 0.0:
        return None
    t = (at - p[axis]) / (q[axis] - p[axis])
    return p + t * (q - p)


def dinowm_move(p: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Move the dot's centre from ``p`` by ``d`` under DINO-WM's contact rule; returns the new centre.

    Args:
        p: current centre ``(x, y)``, inside a room or the door.
        d: the step's displacement ``(dx, dy)``.
    """
    p = np.asarray(p, dtype=np.float64)
    q = p + np.asarray(d, dtype=np.float64)
    # Inside the door: a step up through its top edge (or down through its bottom edge) within the
    # wall's thickness hits the underside (top side) of a wall piece.
    for edge, up in ((_DOOR[1], True), (_DOOR[0], False)):
        if (q[1] > edge > p[1]) if up else (q[1] < edge < p[1]):
            hit = _crossing(p, q, 1, edge)
            if hit is not None and _FACE_L <= hit[0] <= _FACE_R:
                return hit + np.array([PUSHBACK, -PUSHBACK if up else PUSHBACK])
    # The vertical bounds of the dot's side of the dividing wall (the wall has the door), and the borders.
    left, right = (_LO, _FACE_L) if p[0] < WALL_X else (_FACE_R, _HI)
    hits = []
    for x, door in ((left, left == _FACE_R), (right, right == _FACE_L)):
        hit = _crossing(p, q, 0, x)
        if hit is not None and not (door and _DOOR[0] <= hit[1] <= _DOOR[1]):
            hits.append((hit, np.array([PUSHBACK * np.sign(p[0] - x), PUSHBACK])))
            break
    for y in (_LO, _HI):
        hit = _crossing(p, q, 1, y)
        if hit is not None:
            hits.append((hit, np.array([PUSHBACK, PUSHBACK * np.sign(p[1] - y)])))
            break
    if not hits:
        return np.clip(q, _LO, _HI)
    hit, push = min(hits, key=lambda h: float(np.linalg.norm(h[0] - p)))  # the first surface met
    out = hit + push
    out[0] = np.clip(out[0], left, right)
    out[1] = np.clip(out[1], _LO, _HI)
    # As DINO-WM: a pushback that lands on a bound is moved a little inside it.
    for k, (lo, hi) in enumerate(((left, right), (_LO, _HI))):
        if out[k] <= lo:
            out[k] = lo + _INSET
        elif out[k] >= hi:
            out[k] = hi - _INSET
    return out
