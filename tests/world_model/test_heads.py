"""Projector kinds, decoders, alignment and pooled heads."""

from __future__ import annotations

import pytest
import torch

from tcwm_gym.world_model.heads import (
    AlignmentHeads, EmbeddingDecoder, LatentProjector, PolicyHead, ProprioHead, VisualDecoder,
)


def _n_params(m: torch.nn.Module) -> int:
    return sum(p.numel() for p in m.parameters() if p.requires_grad)


def test_projector_kinds():
    torch.manual_seed(0)
    x = torch.randn(2, 3, 16, 40)
    for kind in ("linear", "mlp", "random"):
        assert LatentProjector(40, 8, kind)(x).shape == (2, 3, 16, 8)
    assert _n_params(LatentProjector(40, 8, "linear")) == 40 * 8 + 8
    assert _n_params(LatentProjector(40, 8, "mlp")) == 40 * 128 + 128 + 128 * 8 + 8
    with pytest.raises(ValueError, match="projector kind"):
        LatentProjector(40, 8, "vae")


def test_random_projector_is_fixed_saved_and_orthonormal():
    torch.manual_seed(0)
    q = LatentProjector(40, 8, "random")
    assert _n_params(q) == 0 and list(q.parameters()) == []
    assert "weight" in q.state_dict()
    w = q.weight
    assert torch.allclose(w @ w.T, torch.eye(8), atol=1e-5)
    torch.manual_seed(0)
    assert torch.equal(LatentProjector(40, 8, "random").weight, w)  # deterministic under the seed
    assert LatentProjector(4, 8, "random").weight.shape == (8, 4)


def test_embedding_decoder_shape():
    dec = EmbeddingDecoder(8, token_dim=20, proprio_emb_dim=4)
    assert dec(torch.zeros(2, 3, 16, 8)).shape == (2, 3, 16, 24)


def test_alignment_heads():
    torch.manual_seed(0)
    heads = AlignmentHeads(d_z=8, d_s=3, proprio_dim=5)
    assert heads.g(torch.zeros(4, 8)).shape == (4, 3)
    assert heads.h(torch.zeros(4, 5)).shape == (4, 3)
    assert float(heads.l1_penalty().detach()) == pytest.approx(float(heads.g.weight.detach().abs().sum()))
    with torch.no_grad():
        heads.g.weight[:, 2] = 0.0
    rel = heads.relevance()
    assert rel.shape == (8,) and rel[2] == 0 and (rel[[0, 1, 3]] > 0).all()


def test_pooled_heads_are_patch_permutation_invariant():
    torch.manual_seed(0)
    x = torch.randn(2, 3, 16, 12)
    for cls in (ProprioHead, PolicyHead):
        head = cls(12, 5)
        y = head(x)
        assert y.shape == (2, 3, 5)
        assert torch.allclose(y, head(x[..., torch.randperm(16), :]), atol=1e-6)


@pytest.mark.parametrize("size", [64, 128])
def test_visual_decoder(size):
    torch.manual_seed(0)
    dec = VisualDecoder(token_dim=20, num_tokens=16, image_size=size, channels=32)
    with torch.no_grad():
        img = dec(torch.randn(2, 3, 16, 20))
    assert img.shape == (2, 3, 3, size, size)
    assert float(img.min()) >= 0.0 and float(img.max()) <= 1.0
    frames = VisualDecoder.to_uint8(img)
    assert frames.dtype == torch.uint8 and frames.shape == (2, 3, size, size, 3)


def test_visual_decoder_errors():
    with pytest.raises(ValueError, match="square"):
        VisualDecoder(8, num_tokens=12)
    with pytest.raises(ValueError, match="power of two"):
        VisualDecoder(8, num_tokens=16, image_size=96)
