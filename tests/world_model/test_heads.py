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
    assert heads.project(torch.zeros(4, 8)).shape == (4, 3)
    assert heads.h(torch.zeros(4, 5)).shape == (4, 3)
    w = heads.g.weight.detach()
    assert float(heads.l1_penalty().detach()) == pytest.approx(float(w.norm(dim=0).sum()))
    l1 = AlignmentHeads(d_z=8, d_s=3, proprio_dim=5, select="l1")
    assert float(l1.l1_penalty().detach()) == pytest.approx(float(l1.g.weight.detach().abs().sum()))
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


def test_group_prox_step_is_the_column_soft_threshold():
    torch.manual_seed(0)
    heads = AlignmentHeads(d_z=6, d_s=2, proprio_dim=3)
    with torch.no_grad():
        heads.g.weight.copy_(torch.tensor([[3.0, 0.1, 0.0, 1.0, 0.0, 0.2], [4.0, 0.0, 0.0, 0.0, 0.5, 0.0]]))
    heads.g_norm.fill_(1.0)
    heads.prox_step(0.5)
    w = heads.g.weight.detach()
    # Column norms 5, 0.1, 0, 1, 0.5, 0.2 shrink by 0.5: only columns 0 (4.5) and 3 (0.5) survive,
    # directions kept; then W is rescaled to Frobenius norm 1.
    scale = 1.0 / (4.5 ** 2 + 0.5 ** 2) ** 0.5
    torch.testing.assert_close(w[:, 0], torch.tensor([2.7, 3.6]) * scale)
    torch.testing.assert_close(w[:, 3], torch.tensor([0.5, 0.0]) * scale)
    assert (w[:, [1, 2, 4, 5]] == 0).all() and float(w.norm()) == pytest.approx(1.0)
    l1 = AlignmentHeads(d_z=6, d_s=2, proprio_dim=3, select="l1")
    before = l1.g.weight.detach().clone()
    l1.prox_step(0.5)
    assert torch.equal(before, l1.g.weight.detach())


def test_slice_selection_reads_only_the_first_d_s_dims():
    torch.manual_seed(0)
    heads = AlignmentHeads(d_z=8, d_s=3, proprio_dim=5, select="slice")
    z = torch.randn(4, 8)
    z2 = z.clone()
    z2[:, 3:] = torch.randn(4, 5)
    torch.testing.assert_close(heads.project(z), heads.project(z2))
    rel = heads.relevance()
    assert rel.shape == (8,) and (rel[:3] > 0).all() and (rel[3:] == 0).all()
    with pytest.raises(ValueError, match="unknown"):
        AlignmentHeads(d_z=8, d_s=3, proprio_dim=5, select="gate")
