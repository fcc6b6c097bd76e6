"""Small modules around the predictor: projector q, decoders, alignment and pooled heads.

* :class:`LatentProjector` — the latent encoder ``q``: per patch ``x -> z``.
* :class:`EmbeddingDecoder` — ``f_dec``: per patch linear ``z -> x_hat`` (regulariser L_rec).
* :class:`AlignmentHeads` — ``g_phi`` (linear, column-sparse) and ``h_psi`` (MLP) of L_align.
* :class:`ProprioHead` / :class:`PolicyHead` — ``f^p_eta`` and MuZero's ``f^pi``, pooled over patches.
* :class:`VisualDecoder` — token grid -> RGB image, for visualisation only.

Example:
    >>> import torch
    >>> from tcwm_gym.world_model.heads import LatentProjector
    >>> q = LatentProjector(336, 64, kind="random")
    >>> q(torch.zeros(2, 16, 336)).shape, sum(p.numel() for p in q.parameters())
    (torch.Size([2, 16, 64]), 0)
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

__all__ = [
    "LatentProjector", "EmbeddingDecoder", "AlignmentHeads", "PooledHead", "ProprioHead",
    "PolicyHead", "VisualDecoder",
]


def _mlp(in_dim: int, out_dim: int, hidden: int) -> nn.Module:
    """Linear if ``hidden == 0``, else Linear-GELU-Linear."""
    if hidden <= 0:
        return nn.Linear(in_dim, out_dim)
    return nn.Sequential(nn.Linear(in_dim, hidden), nn.GELU(), nn.Linear(hidden, out_dim))


class LatentProjector(nn.Module):
    """The latent encoder ``q``, applied independently to every patch.

    Args:
        in_dim: Joint-embedding width ``D + proprio_emb_dim``.
        out_dim: Latent width ``d_z``.
        kind: ``"linear"`` (paper), ``"mlp"`` (2 layers, hidden ``hidden``, GELU) or ``"random"``:
            a fixed projection with orthonormal rows (per-coordinate scale of ``x`` is kept), held
            as a buffer so it is saved in the state dict but never trained.
        hidden: Hidden width of the ``"mlp"`` kind.
    """

    def __init__(self, in_dim: int, out_dim: int, kind: str = "linear", hidden: int = 128) -> None:
        super().__init__()
        self.kind = kind
        if kind == "linear":
            self.net: nn.Module | None = nn.Linear(in_dim, out_dim)
        elif kind == "mlp":
            self.net = _mlp(in_dim, out_dim, hidden)
        elif kind == "random":
            self.net = None
            g = torch.randn(max(in_dim, out_dim), min(in_dim, out_dim))
            basis, _ = torch.linalg.qr(g)  # orthonormal columns
            weight = basis.T if out_dim <= in_dim else basis  # (out_dim, in_dim)
            self.register_buffer("weight", weight.contiguous())
        else:
            raise ValueError(f"projector kind {kind!r} is unknown; use 'linear', 'mlp' or 'random'")

    def forward(self, x: Tensor) -> Tensor:
        """Map ``(..., in_dim)`` to ``(..., out_dim)``."""
        if self.net is None:
            return x @ self.weight.T
        return self.net(x)


class EmbeddingDecoder(nn.Module):
    """Linear ``f_dec``: ``z -> x_hat = [visual tokens, proprio embedding]`` per patch.

    The paper's ``x_t`` is the joint embedding, so both parts are reconstructed; the model
    exposes the visual part as ``decode_embedding`` (what the visual decoder and the
    embedding-space metrics consume) and the joint output as ``decode_joint``.
    """

    def __init__(self, d_z: int, token_dim: int, proprio_emb_dim: int) -> None:
        super().__init__()
        self.token_dim = token_dim
        self.linear = nn.Linear(d_z, token_dim + proprio_emb_dim)

    def forward(self, z: Tensor) -> Tensor:
        """Map ``(..., d_z)`` to ``(..., token_dim + proprio_emb_dim)``."""
        return self.linear(z)


class AlignmentHeads(nn.Module):
    """``g_phi`` (linear ``d_z -> d_s``, column-sparse) and ``h_psi`` (MLP ``proprio_dim -> d_s``).

    The latent dims whose column of ``W_g`` survives the sparsity form the task-centric block
    ``z^s`` (:meth:`relevance`); ``d_s`` is only an upper bound on its width. ``select``:

    * ``"group"``: an L2,1 penalty ``lam * sum_j ||W_g[:, j]||_2`` applied by a proximal step
      after every optimiser step (:meth:`prox_step`), which sets whole columns exactly to zero.
      InfoNCE on cosine similarity does not see the scale of ``g_phi``, so a bare penalty would
      only shrink all of ``W_g`` towards zero together; the step therefore puts ``W_g`` back to
      its initial Frobenius norm afterwards, which turns the penalty into a competition between
      columns (the L2,1 norm at a fixed L2 norm is smallest when few columns carry it).
    * ``"l1"``: an elementwise L1 penalty added to the loss (rarely zeroes a whole column).
    * ``"slice"``: ``g_phi`` reads only the first ``d_s`` dims (the official code's fixed split).
    """

    def __init__(self, d_z: int, d_s: int, proprio_dim: int, hidden: int = 128, select: str = "group") -> None:
        super().__init__()
        if select not in ("group", "l1", "slice"):
            raise ValueError(f"z^s selection {select!r} is unknown; use 'group', 'l1' or 'slice'")
        self.select, self.d_z, self.d_s = select, d_z, d_s
        self.g = nn.Linear(d_s if select == "slice" else d_z, d_s)
        self.h = _mlp(proprio_dim, d_s, hidden)
        # Not saved: only the training-time prox step reads it, and a run rebuilds it from the seeded init.
        self.register_buffer("g_norm", self.g.weight.detach().norm().clone(), persistent=False)

    def project(self, z: Tensor) -> Tensor:
        """``g_phi(z)``: ``(..., d_z) -> (..., d_s)``."""
        return self.g(z[..., : self.d_s] if self.select == "slice" else z)

    def l1_penalty(self) -> Tensor:
        """The sparsity penalty's value: ``||W_g||_1`` (l1), ``sum_j ||W_g[:, j]||_2`` (group), 0 (slice)."""
        w = self.g.weight
        if self.select == "l1":
            return w.abs().sum()
        if self.select == "group":
            return w.norm(dim=0).sum()
        return w.new_zeros(())

    @torch.no_grad()
    def prox_step(self, step_size: float) -> None:
        """Group soft-threshold of the columns of ``W_g`` (``select="group"`` only; no-op otherwise).

        ``W[:, j] <- W[:, j] * max(0, 1 - step_size / ||W[:, j]||)``: the proximal operator of
        ``step_size * sum_j ||W[:, j]||``, so a column the alignment does not keep pulling on goes
        to 0; then ``W`` is rescaled to its initial Frobenius norm (zero columns stay zero).
        """
        if self.select != "group" or step_size <= 0:
            return
        w = self.g.weight
        norms = w.norm(dim=0, keepdim=True)
        w.mul_((1 - step_size / norms.clamp_min(1e-12)).clamp_min(0.0))
        total = w.norm()
        if total > 0:
            w.mul_(self.g_norm / total)

    def relevance(self) -> Tensor:
        """Column norms of ``W_g`` over all ``d_z`` latent dims: how much each feeds ``g_phi``."""
        norms = self.g.weight.detach().norm(dim=0)
        if self.select == "slice":
            return torch.cat([norms, norms.new_zeros(self.d_z - self.d_s)])
        return norms


class PooledHead(nn.Module):
    """Mean over patches ``(..., N, in_dim) -> (..., in_dim)``, then an MLP to ``out_dim``."""

    def __init__(self, in_dim: int, out_dim: int, hidden: int = 128) -> None:
        super().__init__()
        self.net = _mlp(in_dim, out_dim, hidden)

    def forward(self, x: Tensor) -> Tensor:
        """Map per-patch features ``(..., N, in_dim)`` to ``(..., out_dim)``."""
        return self.net(x.mean(dim=-2))


class ProprioHead(PooledHead):
    """``f^p_eta``: predicts the standardised proprio ``s^p_{t+1}`` from predictor features of frame t."""


class PolicyHead(PooledHead):
    """MuZero's ``f^pi``: predicts the (frameskip-concatenated) action ``a_t`` from ``z_t``."""


class VisualDecoder(nn.Module):
    """Transposed-conv decoder from a token grid to an RGB image in ``[0, 1]``.

    For visualisation only: train it on detached embeddings so it never shapes the model.

    Args:
        token_dim: Channels per token ``C``.
        num_tokens: ``N = g * g`` (square grid, row-major).
        image_size: Output side length; ``image_size / g`` must be a power of two.
        channels: Width of the first feature map (halved at every upsampling, min 16).
    """

    def __init__(self, token_dim: int, num_tokens: int, image_size: int = 64, channels: int = 128) -> None:
        super().__init__()
        grid = math.isqrt(num_tokens)
        if grid * grid != num_tokens:
            raise ValueError(f"num_tokens={num_tokens} is not a square grid; VisualDecoder needs N = g*g")
        scale = image_size // grid
        if image_size % grid or scale & (scale - 1):
            raise ValueError(f"image_size={image_size} must be grid ({grid}) times a power of two")
        self.grid, self.image_size = grid, image_size
        self.stem = nn.Conv2d(token_dim, channels, kernel_size=1)
        layers: list[nn.Module] = []
        ch = channels
        for _ in range(int(math.log2(scale))):
            nxt = max(ch // 2, 16)
            layers += [nn.GELU(), nn.ConvTranspose2d(ch, nxt, kernel_size=4, stride=2, padding=1)]
            ch = nxt
        layers += [nn.GELU(), nn.Conv2d(ch, 3, kernel_size=3, padding=1)]
        self.body = nn.Sequential(*layers)

    def forward(self, tokens: Tensor) -> Tensor:
        """Map ``(..., N, C)`` tokens to ``(..., 3, image_size, image_size)`` images in ``[0, 1]``."""
        lead, c = tokens.shape[:-2], tokens.shape[-1]
        x = tokens.reshape(-1, self.grid, self.grid, c).permute(0, 3, 1, 2)
        img = torch.sigmoid(self.body(self.stem(x)))
        return img.reshape(*lead, 3, self.image_size, self.image_size)

    @staticmethod
    def to_uint8(images: Tensor) -> Tensor:
        """``(..., 3, H, W)`` floats in ``[0, 1]`` -> ``(..., H, W, 3)`` uint8 (upright frames)."""
        return (images.detach().clamp(0, 1) * 255).round().to(torch.uint8).movedim(-3, -1)
