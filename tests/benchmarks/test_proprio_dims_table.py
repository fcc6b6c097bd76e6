"""Proprio-dims benchmark rows: the headline, the median and the worst dims, from eval metrics."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks import proprio_dims
from tcwm_gym.evaluation.proprio_dims import proprio_dim_table


def _metrics():
    y = np.array([[0.0, 1.0, 5.0], [2.0, 1.001, 7.0], [4.0, 0.999, 9.0]])
    t = proprio_dim_table(("x", "quat", "v"), y, [0.99, 0.1, 0.9], {1: [0.95, -4.6, 0.5], 5: [0.9, -3.0, 0.2]})
    return {"proprio_dims": t, "summary": {"state_r2_proprio_h1": float(np.mean([0.95, -4.6, 0.5])),
                                           "state_r2_proprio_h5": float(np.mean([0.9, -3.0, 0.2]))}}


def test_row_names_the_worst_dims_in_order():
    row = proprio_dims.row_of("can", _metrics(), "abc123", 1.5)
    assert row["median_h1"] == pytest.approx(0.5) and row["mean_h1"] == pytest.approx(-1.05)
    assert row["worst_h1"].startswith("quat: -4.600 / -3.000 (enc 0.100; std 0.000816")
    assert row["worst2_h1"].startswith("v: 0.500 / 0.200") and row["worst3_h1"].startswith("x: 0.950")
    assert row["proprio_dim"] == 3 and row["dims"]["names"] == ["x", "quat", "v"]
    assert set(proprio_dims.COLUMNS) <= set(row)
