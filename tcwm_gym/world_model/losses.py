"""Loss functions and latent diagnostics: InfoNCE (paper eq. ``infonce``) and effective rank.

Example:
    >>> import torch
    >>> from tcwm_gym.world_model.losses import info_nce, effective_rank
    >>> a = torch.eye(4)
    >>> float(info_nce(a, a, tau=0.01)) < 1e-6
    True
    >>> round(effective_rank(torch.eye(4)), 3)
    4.0
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

__all__ = ["info_nce", "effective_rank"]


def info_nce(a: Tensor, b: Tensor, tau: float, symmetric: bool = False) -> Tensor:
    """InfoNCE with cosine similarity and in-batch negatives.

    Row ``i`` of ``a`` is the anchor (``g_phi(z^s_i)``), row ``i`` of ``b`` its positive
    (``h_psi(s^p_i)``) and the other rows of ``b`` its negatives:
    ``mean_i -log softmax_j(cos(a_i, b_j) / tau)[i]``.

    Args:
        a: ``(M, d)`` anchors.
        b: ``(M, d)`` positives, aligned with ``a`` row by row.
        tau: Temperature (> 0).
        symmetric: Also average the ``b -> a`` direction (CLIP-style); the paper's eq. is one-sided.

    Returns:
        Scalar loss.
    """
    if a.shape != b.shape or a.dim() != 2:
        raise ValueError(f"info_nce needs two (M, d) tensors of one shape, got {tuple(a.shape)} and {tuple(b.shape)}")
    if tau <= 0:
        raise ValueError(f"tau={tau} must be > 0")
    logits = F.normalize(a, dim=-1) @ F.normalize(b, dim=-1).T / tau
    labels = torch.arange(a.shape[0], device=a.device)
    loss = F.cross_entropy(logits, labels)
    if symmetric:
        loss = 0.5 * (loss + F.cross_entropy(logits.T, labels))
    return loss


@torch.no_grad()
def effective_rank(z: Tensor, center: bool = False, eps: float = 1e-12) -> float:
    """Effective rank (Roy & Vetterli 2007): ``exp(entropy(sigma / sum(sigma)))``.

    Args:
        z: ``(..., d)`` samples; leading dims are flattened into rows.
        center: Subtract the mean row first (measures spread rather than offset).
        eps: Guards ``log(0)``.

    Returns:
        A float in ``[1, min(M, d)]`` (0.0 for an all-zero input).
    """
    x = z.detach().reshape(-1, z.shape[-1]).double()
    if center:
        x = x - x.mean(dim=0, keepdim=True)
    s = torch.linalg.svdvals(x)
    total = s.sum()
    if total <= 0:
        return 0.0
    p = s / total
    entropy = -(p * torch.log(p + eps)).sum()
    return float(torch.exp(entropy))
