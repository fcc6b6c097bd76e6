"""Frame-causal mask and the ViT predictor's causality / prefix properties."""

from __future__ import annotations

import pytest
import torch

from tcwm_gym.world_model.predictor import ViTPredictor, frame_causal_mask


def test_mask_structure():
    m = frame_causal_mask(3, 2)
    assert m.dtype == torch.bool and m.shape == (6, 6)
    expected = torch.tensor([
        [1, 1, 0, 0, 0, 0],
        [1, 1, 0, 0, 0, 0],
        [1, 1, 1, 1, 0, 0],
        [1, 1, 1, 1, 0, 0],
        [1, 1, 1, 1, 1, 1],
        [1, 1, 1, 1, 1, 1],
    ], dtype=torch.bool)
    assert torch.equal(m, expected)
    # Prefix property the predictor relies on for short windows.
    assert torch.equal(frame_causal_mask(2, 2), m[:4, :4])
    with pytest.raises(ValueError):
        frame_causal_mask(0, 4)


def _net(causal: bool = True) -> ViTPredictor:
    torch.manual_seed(0)
    return ViTPredictor(dim=16, num_frames=4, tokens_per_frame=3, depth=2, heads=2, mlp_dim=32, causal=causal).eval()


@pytest.mark.parametrize("k", [1, 2, 3])
def test_changing_frame_k_leaves_earlier_outputs(k):
    net = _net()
    x = torch.randn(2, 4, 3, 16)
    x2 = x.clone()
    x2[:, k] += torch.randn(2, 3, 16)
    y, y2 = net(x), net(x2)
    assert torch.allclose(y[:, :k], y2[:, :k], atol=1e-6)
    assert not torch.allclose(y[:, k:], y2[:, k:], atol=1e-4)


def test_non_causal_leaks_future():
    net = _net(causal=False)
    x = torch.randn(2, 4, 3, 16)
    x2 = x.clone()
    x2[:, 3] += torch.randn(2, 3, 16)
    assert not torch.allclose(net(x)[:, 0], net(x2)[:, 0], atol=1e-4)


def test_short_window_equals_prefix_of_full_window():
    net = _net()
    x = torch.randn(5, 4, 3, 16)
    full = net(x)
    assert net(x[:, :2]).shape == (5, 2, 3, 16)
    assert torch.allclose(net(x[:, :2]), full[:, :2], atol=1e-5)


def test_shape_errors():
    net = _net()
    with pytest.raises(ValueError, match="slide the window"):
        net(torch.zeros(1, 5, 3, 16))
    with pytest.raises(ValueError):
        net(torch.zeros(1, 2, 4, 16))
    with pytest.raises(ValueError, match="divisible"):
        ViTPredictor(dim=10, num_frames=2, tokens_per_frame=2, heads=4)
