"""InfoNCE and effective rank against hand-computed values."""

from __future__ import annotations

import math

import pytest
import torch

from tcwm_gym.world_model.losses import effective_rank, info_nce


def test_info_nce_aligned_small_tau_near_zero():
    torch.manual_seed(0)
    a = torch.randn(16, 8)
    assert float(info_nce(a, a, tau=0.01)) < 1e-3


def test_info_nce_aligned_lower_than_shuffled():
    torch.manual_seed(0)
    a = torch.randn(32, 8)
    b = a + 0.1 * torch.randn(32, 8)
    perm = torch.roll(torch.arange(32), 1)
    assert float(info_nce(a, b, 0.1)) < float(info_nce(a, b[perm], 0.1)) - 1.0


def test_info_nce_hand_computed_3x2():
    a = torch.tensor([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    b = torch.tensor([[1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    r = 1 / math.sqrt(2)
    tau = 0.5
    # cosine similarities, row i = anchor a_i against b_0, b_1, b_2; positives on the diagonal.
    cos = [[1.0, r, 0.0], [0.0, r, 1.0], [r, 1.0, r]]
    rows = []
    for i, c in enumerate(cos):
        logits = [v / tau for v in c]
        rows.append(-(logits[i] - math.log(sum(math.exp(v) for v in logits))))
    expected = sum(rows) / 3
    assert float(info_nce(a, b, tau)) == pytest.approx(expected, abs=1e-6)
    assert float(info_nce(2.0 * a, 3.0 * b, tau)) == pytest.approx(expected, abs=1e-6)  # cosine: scale-free
    # symmetric=True averages both directions (this example happens to be direction-symmetric).
    torch.manual_seed(0)
    x, y = torch.randn(6, 3), torch.randn(6, 3)
    sym = float(info_nce(x, y, tau, symmetric=True))
    one_way = float(info_nce(x, y, tau))
    assert sym == pytest.approx(0.5 * (one_way + float(info_nce(y, x, tau))), abs=1e-6)
    assert sym != pytest.approx(one_way, abs=1e-4)


def test_info_nce_errors():
    with pytest.raises(ValueError):
        info_nce(torch.zeros(3, 2), torch.zeros(4, 2), 0.1)
    with pytest.raises(ValueError):
        info_nce(torch.zeros(3, 2), torch.zeros(3, 2), 0.0)


def test_effective_rank():
    torch.manual_seed(0)
    low = torch.randn(200, 2) @ torch.randn(2, 16)
    r_low = effective_rank(low)
    assert 1.0 <= r_low <= 2.0 + 1e-6
    r_iso = effective_rank(torch.randn(4000, 16))
    assert r_iso > 15.0
    assert effective_rank(torch.eye(5)) == pytest.approx(5.0, abs=1e-6)
    assert effective_rank(torch.zeros(4, 3)) == 0.0
    # Leading dims are flattened; centering removes a constant offset (rank 1 -> ~0 spread).
    assert effective_rank(low.reshape(10, 20, 16)) == pytest.approx(r_low)
    offset = torch.ones(50, 8) * 3 + 1e-3 * torch.randn(50, 8)
    assert effective_rank(offset) < 1.1 < effective_rank(offset, center=True)
