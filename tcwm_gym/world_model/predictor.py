"""The ViT transition model ``f_theta`` with a frame-causal attention mask (DINO-WM style).

Tokens of ``T`` frames (``N`` tokens each) are flattened to one sequence of ``T * N``
tokens. With the frame-causal mask a token of frame ``i`` attends to every token of
frames ``<= i`` and to none of later frames, so output frame ``t`` can be trained as the
prediction of frame ``t + 1`` for all ``t`` at once (teacher forcing), and a window with
fewer than ``num_frames`` frames is treated exactly as the first frames of a full one.

Example:
    >>> import torch
    >>> from tcwm_gym.world_model.predictor import ViTPredictor
    >>> net = ViTPredictor(dim=32, num_frames=3, tokens_per_frame=4, depth=2, heads=4, mlp_dim=64)
    >>> net(torch.zeros(5, 3, 4, 32)).shape
    torch.Size([5, 3, 4, 32])
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = ["frame_causal_mask", "ViTPredictor"]


def frame_causal_mask(num_frames: int, tokens_per_frame: int, device: torch.device | str | None = None) -> Tensor:
    """Boolean ``(L, L)`` attention mask, ``L = num_frames * tokens_per_frame``.

    ``mask[i, j]`` is True where query token ``i`` may attend to key token ``j``, i.e. where
    ``frame(j) <= frame(i)`` (the convention of ``F.scaled_dot_product_attention``).
    Use ``torch.where(mask, 0.0, -inf)`` for an additive float mask.
    """
    if num_frames < 1 or tokens_per_frame < 1:
        raise ValueError(f"num_frames={num_frames} and tokens_per_frame={tokens_per_frame} must be >= 1")
    frame = torch.arange(num_frames * tokens_per_frame, device=device) // tokens_per_frame
    return frame[:, None] >= frame[None, :]


class _Attention(nn.Module):
    """Multi-head self-attention on ``F.scaled_dot_product_attention``."""

    def __init__(self, dim: int, heads: int, dropout: float) -> None:
        super().__init__()
        self.heads = heads
        self.dropout = dropout
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)
        self.proj_drop = nn.Dropout(dropout)

    def forward(self, x: Tensor, mask: Tensor | None) -> Tensor:
        b, l, d = x.shape
        q, k, v = self.qkv(x).view(b, l, 3, self.heads, d // self.heads).permute(2, 0, 3, 1, 4)
        out = F.scaled_dot_product_attention(
            q, k, v, attn_mask=mask, dropout_p=self.dropout if self.training else 0.0
        )
        return self.proj_drop(self.proj(out.transpose(1, 2).reshape(b, l, d)))


class _Block(nn.Module):
    """Pre-norm transformer block: x + attn(LN(x)); x + mlp(LN(x))."""

    def __init__(self, dim: int, heads: int, mlp_dim: int, dropout: float) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(dim)
        self.attn = _Attention(dim, heads, dropout)
        self.norm2 = nn.LayerNorm(dim)
        self.mlp = nn.Sequential(
            nn.Linear(dim, mlp_dim), nn.GELU(), nn.Dropout(dropout), nn.Linear(mlp_dim, dim), nn.Dropout(dropout)
        )

    def forward(self, x: Tensor, mask: Tensor | None) -> Tensor:
        x = x + self.attn(self.norm1(x), mask)
        return x + self.mlp(self.norm2(x))


class ViTPredictor(nn.Module):
    """Transformer over ``T <= num_frames`` frames of ``tokens_per_frame`` tokens.

    Args:
        dim: Token width (input and output).
        num_frames: Maximum number of frames (the history length H).
        tokens_per_frame: Tokens per frame ``N``.
        depth: Number of pre-norm blocks.
        heads: Attention heads; must divide ``dim``.
        mlp_dim: Feed-forward hidden width.
        dropout: Dropout in attention and MLP.
        causal: Use :func:`frame_causal_mask`; False gives full attention (leaks the future).
    """

    def __init__(
        self, dim: int, num_frames: int, tokens_per_frame: int, depth: int = 4, heads: int = 4,
        mlp_dim: int = 256, dropout: float = 0.0, causal: bool = True,
    ) -> None:
        super().__init__()
        if dim % heads:
            raise ValueError(f"predictor width {dim} must be divisible by heads={heads}; set pred_dim or pred_heads")
        self.dim, self.num_frames, self.tokens_per_frame = dim, num_frames, tokens_per_frame
        self.causal = causal
        self.pos_embedding = nn.Parameter(torch.randn(1, num_frames * tokens_per_frame, dim) * 0.02)
        self.blocks = nn.ModuleList(_Block(dim, heads, mlp_dim, dropout) for _ in range(depth))
        self.norm = nn.LayerNorm(dim)
        # The mask for T < num_frames frames is the top-left block of the full one.
        self.register_buffer("mask", frame_causal_mask(num_frames, tokens_per_frame), persistent=False)

    def forward(self, x: Tensor) -> Tensor:
        """Map ``(B, T, N, dim)`` to ``(B, T, N, dim)``; output frame t predicts frame t+1."""
        if x.dim() != 4:
            raise ValueError(f"expected (B, T, N, dim) input, got shape {tuple(x.shape)}")
        b, t, n, d = x.shape
        if t > self.num_frames or n != self.tokens_per_frame or d != self.dim:
            raise ValueError(
                f"input (T={t}, N={n}, dim={d}) does not fit the predictor "
                f"(T <= {self.num_frames}, N = {self.tokens_per_frame}, dim = {self.dim}); slide the window"
            )
        length = t * n
        h = x.reshape(b, length, d) + self.pos_embedding[:, :length]
        mask = self.mask[:length, :length] if self.causal else None
        for block in self.blocks:
            h = block(h, mask)
        return self.norm(h).reshape(b, t, n, d)
