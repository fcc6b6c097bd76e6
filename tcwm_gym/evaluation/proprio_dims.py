"""Proprio R² dimension by dimension: which parts of the robot's state a latent carries.

The headline proprio R² of ``tcwm eval`` is a uniform mean over dimensions, so one dimension
the model cannot predict, or one whose held-out variance is tiny, moves it as much as the rest
together: Push-T's binary contact flag, a nearly constant quaternion component of a robosuite
end effector, hopper's touch sensors. This table names every dimension and gives, side by side,

* ``heldout_std``: its spread over the held-out frames (a tiny one makes its R² fragile),
* ``encoded_r2``: the ridge read from the *encoded* held-out latent (the ceiling a prediction
  can reach with this latent),
* ``predicted_r2_h1`` / ``_h5``: the same probe applied to the latent *predicted* 1 / 5 model
  steps ahead (the numbers the headline averages),

plus the median over dimensions, which one dimension cannot move. The headline mean stays the
number the targets are judged on; the table explains it.

Example:
    >>> import numpy as np
    >>> t = proprio_dim_table(("x", "c"), np.array([[0.0, 1.0], [2.0, 1.0]]), [0.9, 0.5],
    ...                       {1: [0.8, -2.0], 5: [0.7, -3.0]})
    >>> t["worst_h1"][0]["name"], t["median_h1"]
    ('c', -0.6)
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

__all__ = ["proprio_dim_table", "dim_rows", "WORST"]

WORST = 3
"""How many of the worst-predicted dimensions the summary names."""


def _median(values: Sequence[float]) -> float:
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=np.float64)
    return float(np.median(v)) if v.size else float("nan")


def proprio_dim_table(names: Sequence[str], y_val: np.ndarray, encoded_r2: Sequence[float],
                      predicted_r2: dict[int, Sequence[float]]) -> dict[str, Any]:
    """Per-dimension proprio R² of one evaluation.

    Args:
        names: one label per proprio dimension (a task's ``spec.proprio_labels()``).
        y_val: held-out proprio frames ``(N, D)``.
        encoded_r2: per-dim R² of the probe on the encoded held-out latent.
        predicted_r2: ``{horizon: per-dim R²}`` of the probe on predicted latents (horizons 1-based).

    Returns:
        ``{"names", "heldout_std", "encoded_r2", "predicted_r2_h<h>", "median_*", "worst_h1"}``.

    Raises:
        ValueError: a per-dim list whose length is not the number of names.
    """
    y_val = np.asarray(y_val, dtype=np.float64).reshape(len(y_val), -1)
    d = len(names)
    if y_val.shape[1] != d or len(encoded_r2) != d or any(len(v) not in (0, d) for v in predicted_r2.values()):
        raise ValueError(f"{d} proprio names but per-dim values of another length "
                         f"(held-out frames {y_val.shape[1]}, encoded {len(encoded_r2)})")
    table: dict[str, Any] = {"names": list(names), "heldout_std": y_val.std(axis=0).tolist(),
                             "encoded_r2": [float(x) for x in encoded_r2], "median_encoded": _median(encoded_r2)}
    for h, vals in sorted(predicted_r2.items()):
        table[f"predicted_r2_h{h}"] = [float(x) for x in vals] if len(vals) else [float("nan")] * d
        table[f"median_h{h}"] = _median(table[f"predicted_r2_h{h}"])
    h1 = table.get("predicted_r2_h1", [float("nan")] * d)
    ranked = sorted((i for i in range(d) if math.isfinite(h1[i])), key=lambda i: h1[i])[:WORST]
    table["worst_h1"] = [{"dim": i, "name": names[i], "r2": h1[i], "heldout_std": table["heldout_std"][i]}
                         for i in ranked]
    return table


def dim_rows(table: dict[str, Any]) -> list[dict[str, Any]]:
    """One CSV row per dimension of a :func:`proprio_dim_table`."""
    horizons = [k for k in table if k.startswith("predicted_r2_h")]
    return [{"dim": i, "name": n, "heldout_std": table["heldout_std"][i], "encoded_r2": table["encoded_r2"][i],
             **{k.removeprefix("predicted_"): table[k][i] for k in horizons}}
            for i, n in enumerate(table["names"])]
