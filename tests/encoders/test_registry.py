"""Encoder registry: names, loading, describing without weights, rebuilding from info."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tcwm_gym.encoders import (
    DEFAULT_ENCODER,
    EncoderInfo,
    FrozenEncoder,
    describe_encoder,
    encoder_names,
    load_encoder,
    load_encoder_from_info,
)


def test_names_and_default():
    assert encoder_names() == ["efficientnet-lite0", "dinov2-vits14", "random"]
    assert DEFAULT_ENCODER == "efficientnet-lite0"


def test_unknown_name_lists_valid_ones():
    with pytest.raises(ValueError, match="efficientnet-lite0, dinov2-vits14, random"):
        load_encoder("resnet50")
    with pytest.raises(ValueError, match="choose one of"):
        describe_encoder("resnet50")


@pytest.mark.parametrize(
    "name, kwargs, grid, dim",
    [
        ("efficientnet-lite0", {}, (4, 4), 320),
        ("efficientnet-lite0", {"layer": "stride16", "input_size": 64}, (4, 4), 112),
        ("dinov2-vits14", {}, (16, 16), 384),
        ("dinov2-vits14", {"input_size": 112, "path": "/nonexistent"}, (8, 8), 384),
        ("random", {"dim": 64, "grid": 2}, (2, 2), 64),
    ],
)
def test_describe_without_loading(name, kwargs, grid, dim):
    info = describe_encoder(name, **kwargs)
    assert isinstance(info, EncoderInfo) and info.name == name
    assert (info.grid, info.dim) == (grid, dim)


@pytest.mark.parametrize("name, kwargs", [("efficientnet-lite0", {}), ("random", {"seed": 3, "dim": 32})])
def test_load_matches_describe_and_roundtrips(name, kwargs):
    enc = load_encoder(name, **kwargs)
    assert isinstance(enc, FrozenEncoder)
    described = describe_encoder(name, **kwargs)
    assert (enc.info.grid, enc.info.dim, enc.info.layer) == (described.grid, described.dim, described.layer)
    d = enc.to_dict()
    assert EncoderInfo.from_dict(d) == enc.info and d["num_tokens"] == enc.info.num_tokens
    rebuilt = load_encoder_from_info(d)
    frames = np.random.default_rng(0).integers(0, 256, (2, 96, 96, 3), dtype=np.uint8)
    assert rebuilt.info == enc.info
    assert torch.equal(rebuilt.encode(frames), enc.encode(frames))


def test_rebuild_rejects_shape_mismatch():
    info = describe_encoder("efficientnet-lite0")
    stale = EncoderInfo.from_dict({**info.to_dict(), "grid": [8, 8]})
    with pytest.raises(ValueError, match="expects"):
        load_encoder_from_info(stale)


def test_dinov2_load_without_weights_says_how(tmp_path):
    with pytest.raises(FileNotFoundError, match="huggingface-cli download"):
        load_encoder("dinov2-vits14", path=tmp_path)
