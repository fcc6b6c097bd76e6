"""The world model: TC-WM (paper §2.2, eq. ``overall-model``) and the DINO-WM / MuZero baselines.

Shapes: ``B`` batch, ``T`` frames, ``N`` tokens per frame, ``D`` token width, ``P`` proprio
width, ``A = action_dim * frameskip`` (one model step consumes the ``frameskip`` env actions
concatenated). ``actions[:, t]`` is the action applied at frame ``t`` (it leads to ``t + 1``).

What the latent ``z`` is, per ``cfg.method``:

* ``tcwm`` / ``muzero``: ``z = q([tokens, W_p s^p])`` per patch, ``(B, T, N, d_z)``.
* ``dinowm``: no projection, ``z = [tokens, W_p s^p]`` per patch, ``(B, T, N, D + proprio_emb_dim)``
  (DINO-WM's channel-concatenated embedding without the action channels).
  :meth:`WorldModel.split_latent` separates the visual part ``z[..., :D]`` (what DINO-WM's
  planner compares, plus ``alpha`` times the proprio part) from the proprio-embedding part.

Example:
    >>> import torch
    >>> from tcwm_gym.world_model import ModelConfig, WorldModel
    >>> m = WorldModel(ModelConfig(), token_dim=320, num_tokens=16, proprio_dim=17, action_dim=6)
    >>> batch = {"tokens": torch.randn(2, 4, 16, 320), "proprio": torch.randn(2, 4, 17),
    ...          "actions": torch.randn(2, 4, 30)}
    >>> total, terms = m.loss(batch)
    >>> sorted(terms)
    ['align', 'align_nce', 'l1_g', 'rec', 's_dyn', 'total', 'z_dyn']
"""

from __future__ import annotations

from typing import Mapping

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .config import ModelConfig
from .heads import AlignmentHeads, EmbeddingDecoder, LatentProjector, PolicyHead, ProprioHead
from .losses import info_nce
from .predictor import ViTPredictor

__all__ = ["WorldModel"]


class WorldModel(nn.Module):
    """Latent world model on precomputed frozen patch tokens (never holds the encoder).

    Args:
        cfg: Hyper-parameters (:class:`ModelConfig`).
        token_dim: Width ``D`` of the frozen visual tokens.
        num_tokens: Tokens per frame ``N``.
        proprio_dim: Width ``P`` of the (standardised) proprio vector.
        action_dim: Per-env-step action width; the model embeds ``action_dim * cfg.frameskip``.
    """

    def __init__(self, cfg: ModelConfig, token_dim: int, num_tokens: int, proprio_dim: int, action_dim: int) -> None:
        super().__init__()
        for name, v in (("token_dim", token_dim), ("num_tokens", num_tokens),
                        ("proprio_dim", proprio_dim), ("action_dim", action_dim)):
            if int(v) < 1:
                raise ValueError(f"{name}={v} must be >= 1")
        self.cfg = cfg
        self.token_dim, self.num_tokens = int(token_dim), int(num_tokens)
        self.proprio_dim, self.action_dim = int(proprio_dim), int(action_dim)
        self.action_input_dim = self.action_dim * cfg.frameskip
        joint_dim = self.token_dim + cfg.proprio_emb_dim

        self.proprio_embed = nn.Linear(self.proprio_dim, cfg.proprio_emb_dim)
        self.action_embed = nn.Linear(self.action_input_dim, cfg.action_emb_dim)
        if cfg.method == "dinowm":
            self.projector: LatentProjector | None = None
            self.latent_dim = joint_dim
        else:
            self.projector = LatentProjector(joint_dim, cfg.d_z, cfg.projector)
            self.latent_dim = cfg.d_z

        in_width = self.latent_dim + cfg.action_emb_dim
        width = cfg.pred_dim or in_width
        self.pred_in: nn.Module = nn.Identity() if width == in_width else nn.Linear(in_width, width)
        self.predictor = ViTPredictor(width, cfg.num_hist, self.num_tokens, cfg.pred_depth, cfg.pred_heads,
                                      cfg.pred_mlp_dim, cfg.dropout, cfg.causal)
        # Linear read-out of the next latent (DINO-WM slices its final LayerNorm output instead,
        # which this map can represent).
        self.pred_out = nn.Linear(width, self.latent_dim)

        tcwm = cfg.method == "tcwm"
        self.proprio_head = ProprioHead(width, self.proprio_dim) if tcwm and cfg.use_sdyn else None
        self.align_heads = (AlignmentHeads(cfg.d_z, cfg.d_s, self.proprio_dim, select=cfg.zs_select)
                            if tcwm and cfg.use_align else None)
        self.decoder = EmbeddingDecoder(cfg.d_z, self.token_dim, cfg.proprio_emb_dim) if tcwm and cfg.use_rec else None
        self.policy_head = PolicyHead(cfg.d_z, self.action_input_dim) if cfg.method == "muzero" else None

    # ------------------------------------------------------------------ description
    @property
    def build_kwargs(self) -> dict[str, int]:
        """The constructor's size arguments (besides ``cfg``), for self-describing checkpoints."""
        return {"token_dim": self.token_dim, "num_tokens": self.num_tokens,
                "proprio_dim": self.proprio_dim, "action_dim": self.action_dim}

    def num_parameters(self, trainable_only: bool = True) -> int:
        """Number of (trainable) parameters; the ``random`` projector's buffer is not counted."""
        return sum(p.numel() for p in self.parameters() if p.requires_grad or not trainable_only)

    # ------------------------------------------------------------------ encoding
    def _param(self) -> Tensor:
        return self.proprio_embed.weight

    def joint_embedding(self, tokens: Tensor, proprio: Tensor) -> Tensor:
        """``x = [tokens, W_p s^p tiled per patch]``: ``(..., N, D), (..., P) -> (..., N, D + E_p)``."""
        if tokens.shape[-2:] != (self.num_tokens, self.token_dim):
            raise ValueError(
                f"tokens have shape {tuple(tokens.shape)}; "
                f"expected (..., {self.num_tokens}, {self.token_dim})"
            )
        if proprio.shape[-1] != self.proprio_dim or proprio.shape[:-1] != tokens.shape[:-2]:
            raise ValueError(
                f"proprio has shape {tuple(proprio.shape)}; "
                f"expected {tuple(tokens.shape[:-2])} + ({self.proprio_dim},)"
            )
        p = self._param()
        tokens, proprio = tokens.to(p), proprio.to(p)
        emb = self.proprio_embed(proprio).unsqueeze(-2).expand(*tokens.shape[:-1], -1)
        return torch.cat([tokens, emb], dim=-1)

    def encode(self, tokens: Tensor, proprio: Tensor) -> Tensor:
        """Latent ``z``: ``(B, T, N, D), (B, T, P) -> (B, T, N, latent_dim)`` (any leading dims)."""
        x = self.joint_embedding(tokens, proprio)
        return x if self.projector is None else self.projector(x)

    def pooled(self, z: Tensor) -> Tensor:
        """Mean over patches: ``(..., N, d) -> (..., d)``."""
        return z.mean(dim=-2)

    def split_latent(self, z: Tensor) -> tuple[Tensor, Tensor | None]:
        """``(visual, proprio_emb)`` parts of a dinowm latent; ``(z, None)`` for tcwm/muzero."""
        if self.cfg.method == "dinowm":
            return z[..., : self.token_dim], z[..., self.token_dim :]
        return z, None

    # ------------------------------------------------------------------ dynamics
    def _check_actions(self, a: Tensor) -> Tensor:
        if a.shape[-1] != self.action_input_dim:
            raise ValueError(
                f"actions have width {a.shape[-1]} but the model expects action_dim*frameskip="
                f"{self.action_dim}*{self.cfg.frameskip}={self.action_input_dim}; concatenate the frameskip env actions"
            )
        return a.to(self._param())

    def dynamics(self, z: Tensor, a: Tensor) -> tuple[Tensor, Tensor]:
        """Teacher-forced pass: ``(B, T, N, d), (B, T, A) -> (z_next (B, T, N, d), hidden (B, T, N, W))``.

        Output frame ``t`` is the prediction of frame ``t + 1``; ``hidden`` is the predictor's
        final (normalised) features, read by the proprio head.
        """
        a = self._check_actions(a)
        if z.dim() != 4 or a.shape[:2] != z.shape[:2]:
            raise ValueError(f"z {tuple(z.shape)} and actions {tuple(a.shape)} must be (B, T, N, d) and (B, T, A)")
        hidden = self._hidden(z, a)
        return self.pred_out(hidden), hidden

    def _hidden(self, z: Tensor, a: Tensor) -> Tensor:
        a_emb = self.action_embed(a).unsqueeze(2).expand(-1, -1, z.shape[2], -1)
        return self.predictor(self.pred_in(torch.cat([z.to(a_emb), a_emb], dim=-1)))

    def predict_all(self, z: Tensor, a: Tensor) -> Tensor:
        """Teacher-forced next latents over a window: ``(B, T, N, d), (B, T, A) -> (B, T, N, d)``."""
        return self.dynamics(z, a)[0]

    def predict(self, z_hist: Tensor, a_hist: Tensor) -> Tensor:
        """Next latent after the last history frame: ``(B, H, N, d), (B, H, A) -> (B, N, d)``.

        ``a_hist[:, -1]`` is the action applied at the last history frame.
        """
        return self.predict_all(z_hist, a_hist)[:, -1]

    def predict_proprio(self, z: Tensor, a: Tensor) -> Tensor:
        """Teacher-forced ``s^p_{t+1}`` predictions: ``(B, T, N, d), (B, T, A) -> (B, T, P)`` (tcwm)."""
        if self.proprio_head is None:
            raise ValueError(
                f"this model has no proprio head "
                f"(method={self.cfg.method!r}, use_sdyn={self.cfg.use_sdyn})"
            )
        return self.proprio_head(self.dynamics(z, a)[1])

    def rollout(
        self, z_hist: Tensor, actions: Tensor, a_hist: Tensor | None = None, return_proprio: bool = False
    ) -> Tensor | tuple[Tensor, Tensor]:
        """Open-loop imagination with a sliding window of ``cfg.num_hist`` frames.

        Args:
            z_hist: ``(B, H0, N, d)`` observed latents (``H0 >= 1``; only the last ``num_hist`` are used).
            actions: ``(B, K, A)``; ``actions[:, 0]`` is applied at the last history frame.
            a_hist: ``(B, H0 - 1, A)`` actions applied at the earlier history frames; needed iff ``H0 > 1``.
            return_proprio: Also return the proprio-head predictions ``(B, K, P)`` (tcwm).

        Returns:
            ``(B, K, N, d)`` predicted latents (and the proprio predictions).
        """
        b, h0 = z_hist.shape[:2]
        actions = self._check_actions(actions)
        if a_hist is None:
            if h0 > 1:
                raise ValueError(f"z_hist has {h0} frames: pass a_hist with the {h0 - 1} actions applied between them")
            a_hist = actions[:, :0]
        a_hist = self._check_actions(a_hist)
        if a_hist.shape[:2] != (b, h0 - 1) or actions.shape[0] != b:
            raise ValueError(
                f"a_hist {tuple(a_hist.shape)} / actions {tuple(actions.shape)} must be "
                f"(B, H0-1, A) / (B, K, A) with B={b}"
            )
        if return_proprio and self.proprio_head is None:
            raise ValueError(
                f"return_proprio=True needs a proprio head "
                f"(method={self.cfg.method!r}, use_sdyn={self.cfg.use_sdyn})"
            )
        w = self.cfg.num_hist
        frames = list(z_hist[:, -w:].unbind(1))
        h = len(frames)
        acts = torch.cat([a_hist, actions], dim=1)[:, h0 - h :]  # acts[:, j]: action at frames[j]
        preds, props = [], []
        for k in range(actions.shape[1]):
            lo = max(0, h + k - w)
            hidden = self._hidden(torch.stack(frames[lo:], dim=1), acts[:, lo : h + k])[:, -1]
            z_next = self.pred_out(hidden)  # read out the last frame only: planning runs B ~ 300
            preds.append(z_next)
            if return_proprio:
                props.append(self.proprio_head(hidden))  # type: ignore[misc]
            frames.append(z_next)
        out = torch.stack(preds, dim=1) if preds else z_hist.new_zeros(b, 0, *z_hist.shape[2:])
        if return_proprio:
            prop = torch.stack(props, dim=1) if props else out.new_zeros(b, 0, self.proprio_dim)
            return out, prop
        return out

    # ------------------------------------------------------------------ decoding and z^s
    def decode_joint(self, z: Tensor) -> Tensor:
        """``f_dec(z)``: ``(..., N, d) -> (..., N, D + E_p)``, the joint embedding ``x_hat``.

        For dinowm the latent already is the joint embedding and is returned as is.
        """
        if self.cfg.method == "dinowm":
            return z
        if self.decoder is None:
            raise ValueError(
                f"this model has no embedding decoder "
                f"(method={self.cfg.method!r}, use_rec={self.cfg.use_rec})"
            )
        return self.decoder(z)

    def decode_embedding(self, z: Tensor) -> Tensor:
        """Visual part of ``x_hat``: ``(..., N, d) -> (..., N, D)`` (input of the visual decoder)."""
        return self.decode_joint(z)[..., : self.token_dim]

    @torch.no_grad()
    def sparsity_step(self, lr: float) -> None:
        """Proximal step of the group sparsity on ``g_phi`` after an optimiser step with learning rate ``lr``.

        The step size is ``lr * lambda_align * l1_g``: the penalty sits inside ``lambda_align * L_align``.
        A no-op without an alignment head or with ``zs_select`` other than ``"group"``.
        """
        if self.align_heads is not None:
            self.align_heads.prox_step(lr * self.cfg.lambda_align * self.cfg.l1_g)

    def task_relevance(self) -> Tensor:
        """Column norms of ``g_phi``'s sparse weight, ``(d_z,)``: relevance of each latent dim to ``s^p``."""
        if self.align_heads is None:
            raise ValueError(
                f"no alignment head to select z^s from "
                f"(method={self.cfg.method!r}, use_align={self.cfg.use_align})"
            )
        return self.align_heads.relevance()

    def task_mask(self, threshold: float = 0.1) -> Tensor:
        """Boolean ``(d_z,)`` mask of the dims whose relevance exceeds ``threshold * max``."""
        if not 0.0 <= threshold < 1.0:
            raise ValueError(f"threshold={threshold} must be in [0, 1)")
        rel = self.task_relevance()
        return rel > threshold * rel.max()

    def task_dims(self, threshold: float = 0.1) -> Tensor:
        """Sorted indices (int64) of the ``z^s`` dims: relevance above ``threshold * max``, at most ``d_s``.

        ``d_s`` is the upper bound of the paper: when more columns survive, the ``d_s`` largest are kept.
        """
        rel = self.task_relevance()
        keep = torch.nonzero(self.task_mask(threshold)).flatten()
        if len(keep) > self.cfg.d_s:
            keep = keep[rel[keep].argsort(descending=True)[: self.cfg.d_s]]
        return keep.sort().values

    # ------------------------------------------------------------------ losses
    def _unpack(self, batch: Mapping[str, Tensor]) -> tuple[Tensor, Tensor, Tensor]:
        missing = {"tokens", "proprio", "actions"} - set(batch)
        if missing:
            raise ValueError(
                f"batch lacks {sorted(missing)}; "
                f"it needs tokens (B,T,N,D), proprio (B,T,P), actions (B,T|T-1,A)"
            )
        tokens, proprio, actions = batch["tokens"], batch["proprio"], batch["actions"]
        if tokens.dim() != 4:
            raise ValueError(f"tokens must be (B, T, N, D), got {tuple(tokens.shape)}")
        b, t = tokens.shape[:2]
        if not 2 <= t <= self.cfg.num_hist + 1:
            raise ValueError(f"windows have T={t} frames; use 2 <= T <= num_hist+1 = {self.cfg.num_hist + 1}")
        if actions.dim() != 3 or actions.shape[0] != b or actions.shape[1] not in (t, t - 1):
            raise ValueError(f"actions must be (B, T or T-1, A) = ({b}, {t} or {t - 1}, A), got {tuple(actions.shape)}")
        return tokens, proprio, self._check_actions(actions[:, : t - 1])

    def loss_terms(self, batch: Mapping[str, Tensor]) -> dict[str, Tensor]:
        """Unweighted loss terms as tensors plus their weighted sum under ``"total"``.

        ``batch``: ``tokens (B, T, N, D)``, standardised ``proprio (B, T, P)``, ``actions (B, T or T-1, A)``
        with ``T = num_hist + 1`` (or fewer); frames ``1..T-1`` are predicted from ``0..T-2``.
        """
        cfg = self.cfg
        tokens, proprio, a = self._unpack(batch)
        z = self.encode(tokens, proprio)
        target = z[:, 1:]
        if cfg.method == "muzero":
            # MuZero: unroll the dynamics open-loop from z_0, consistency to a stop-gradient target.
            z_hat = self.rollout(z[:, :1], a)
            bc = F.mse_loss(self.policy_head(z[:, :-1]), a)  # type: ignore[misc]
            cons = F.mse_loss(z_hat, target.detach())
            return {"z_dyn": cons, "bc": bc, "total": cons + cfg.muzero_bc_weight * bc}

        z_pred, hidden = self.dynamics(z[:, :-1], a)
        if cfg.method == "dinowm":
            # DINO-WM: one MSE over the visual and proprio-embedding channels, detached target.
            tgt = target.detach()
            d = self.token_dim
            z_dyn = F.mse_loss(z_pred, tgt)
            return {"z_dyn": z_dyn, "z_visual": F.mse_loss(z_pred[..., :d], tgt[..., :d]),
                    "z_proprio": F.mse_loss(z_pred[..., d:], tgt[..., d:]), "total": z_dyn}

        terms: dict[str, Tensor] = {"z_dyn": F.mse_loss(z_pred, target.detach() if cfg.detach_target else target)}
        total = terms["z_dyn"]
        if self.proprio_head is not None:
            terms["s_dyn"] = F.mse_loss(self.proprio_head(hidden), proprio[:, 1:].to(z_pred))
            total = total + cfg.lambda_sdyn * terms["s_dyn"]
        if self.align_heads is not None:
            heads = self.align_heads
            zs = heads.project(self.pooled(z).reshape(-1, z.shape[-1]))
            sp = heads.h(proprio.to(z).reshape(-1, self.proprio_dim))
            terms["align_nce"] = info_nce(zs, sp, cfg.tau)
            terms["l1_g"] = cfg.l1_g * heads.l1_penalty()
            # The group penalty acts through the proximal step (sparsity_step), not the loss: it is
            # logged as l1_g but kept out of align / total, which stay comparable across its strength.
            terms["align"] = terms["align_nce"] + (terms["l1_g"] if cfg.zs_select == "l1" else 0.0)
            total = total + cfg.lambda_align * terms["align"]
        if self.decoder is not None:
            # Target detached: the frozen tokens carry no gradient anyway, and a live W_p s^p target
            # would let L_rec shrink W_p instead of training the decoder.
            x = self.joint_embedding(tokens, proprio).detach()
            terms["rec"] = F.mse_loss(self.decoder(z), x)
            total = total + cfg.lambda_rec * terms["rec"]
        terms["total"] = total
        return terms

    def loss(self, batch: Mapping[str, Tensor]) -> tuple[Tensor, dict[str, float]]:
        """``(total, {term: float})`` for one batch of windows; see :meth:`loss_terms`."""
        terms = self.loss_terms(batch)
        return terms["total"], {k: float(v.detach()) for k, v in terms.items()}
