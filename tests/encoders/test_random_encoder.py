"""Random conv encoder: token shapes, seeded determinism, frozen contract."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tcwm_gym.encoders.random_encoder import describe_random_encoder, load_random_encoder


def _frames(n: int = 3, size: int = 128, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (n, size, size, 3), dtype=np.uint8)


@pytest.mark.parametrize(
    "kwargs, shape",
    [
        ({}, (16, 320)),  # efficientnet-lite0 stride32 @ 128 px
        ({"dim": 112, "input_size": 64}, (16, 112)),  # stride16 @ 64 px
        ({"dim": 384, "grid": 16, "input_size": 224}, (256, 384)),  # DINOv2 ViT-S/14 @ 224
        ({"dim": 8, "grid": 3, "input_size": 50}, (9, 8)),  # sizes that are not powers of two
    ],
)
def test_token_shapes(kwargs, shape):
    enc = load_random_encoder(**kwargs)
    out = enc.encode(_frames(2, enc.info.input_size))
    assert out.shape == (2, *shape) and out.dtype == torch.float32
    assert torch.isfinite(out).all() and out.std() > 0
    assert describe_random_encoder(**kwargs) == enc.info


def test_same_seed_same_tokens_and_global_rng_untouched():
    torch.manual_seed(123)
    before = torch.rand(1)
    torch.manual_seed(123)
    a = load_random_encoder(seed=7)
    assert torch.equal(torch.rand(1), before)  # building the encoder consumed no global RNG
    b = load_random_encoder(seed=7)
    frames = _frames()
    assert torch.equal(a.encode(frames), b.encode(frames))
    assert a.info.weights == "random(seed=7)"


def test_different_seeds_differ():
    frames = _frames()
    a, b = load_random_encoder(seed=0).encode(frames), load_random_encoder(seed=1).encode(frames)
    assert float((a - b).norm() / a.norm()) > 0.5


def test_tokens_depend_on_the_image():
    enc = load_random_encoder()
    a, b = enc.encode(_frames(seed=0)), enc.encode(_frames(seed=1))
    assert float((a - b).norm() / a.norm()) > 0.01


def test_frozen_and_gradient_free():
    enc = load_random_encoder()
    assert not any(p.requires_grad for p in enc.parameters())
    enc.train(True)
    assert not enc.training
    with torch.enable_grad():
        out = enc.encode(_frames(1))
    assert out.grad_fn is None


def test_bad_arguments_and_inputs():
    with pytest.raises(ValueError, match="grid"):
        load_random_encoder(grid=0)
    with pytest.raises(ValueError, match="seed"):
        load_random_encoder(seed=-1)
    with pytest.raises(ValueError, match="uint8"):
        load_random_encoder().encode(np.zeros((1, 8, 8, 3), dtype=np.float64))
