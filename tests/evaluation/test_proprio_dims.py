"""The per-dimension proprio R² table of ``tcwm eval``."""

from __future__ import annotations

import numpy as np
import pytest

from tcwm_gym.evaluation.proprio_dims import dim_rows, proprio_dim_table


def _table():
    y = np.array([[0.0, 1.0, 5.0], [2.0, 1.001, 7.0], [4.0, 0.999, 9.0]])
    return proprio_dim_table(("x", "quat", "v"), y, [0.99, 0.1, 0.9], {1: [0.95, -4.6, 0.5], 5: [0.9, -3.0, 0.2]})


def test_the_worst_dims_are_named_with_their_spread():
    t = _table()
    assert [w["name"] for w in t["worst_h1"]] == ["quat", "v", "x"]
    assert t["worst_h1"][0]["heldout_std"] < 1e-2 and t["heldout_std"][0] == pytest.approx(np.std([0, 2, 4]))
    # The median is not moved by the one very negative dim; the mean would be.
    assert t["median_h1"] == pytest.approx(0.5) and t["median_h5"] == pytest.approx(0.2)
    assert t["median_encoded"] == pytest.approx(0.9)


def test_rows_and_length_checks():
    rows = dim_rows(_table())
    assert [r["name"] for r in rows] == ["x", "quat", "v"] and rows[1]["r2_h1"] == -4.6 and rows[2]["r2_h5"] == 0.2
    with pytest.raises(ValueError, match="3 proprio names"):
        proprio_dim_table(("x", "quat", "v"), np.zeros((3, 2)), [0.0, 0.0], {1: [0.0, 0.0]})
