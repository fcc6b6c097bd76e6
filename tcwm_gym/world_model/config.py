"""World-model hyper-parameters: :class:`ModelConfig` and the named profiles.

Each field carries a one-line docstring right below it; :func:`tcwm_gym.config.add_config_args`
turns those into ``--help`` text. Two profiles are provided:

* ``"cpu"`` (the default): ~16 tokens/frame, ``d_z=64``, ``d_s=16``, a 4-layer predictor;
  one fwd+bwd of a 32-window batch takes tens of milliseconds on one core.
* ``"paper"``: the settings of the paper / official code (MinghaoFu/TC-WM, ``conf/train_tcwm.yaml``)
  on top of DINO-WM's ViT predictor (``conf/predictor/vit.yaml``).

Example:
    >>> from tcwm_gym.world_model.config import ModelConfig, get_profile
    >>> cfg = get_profile("cpu", d_s=8)
    >>> cfg.d_z, cfg.d_s, cfg.active_terms
    (64, 8, ('z_dyn', 's_dyn', 'align', 'rec'))
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Literal

__all__ = ["ModelConfig", "PROFILES", "get_profile", "METHODS", "PROJECTORS"]

METHODS = ("tcwm", "dinowm", "muzero")
PROJECTORS = ("linear", "mlp", "random")

_POSITIVE_INTS = (
    "num_hist", "frameskip", "d_z", "d_s", "proprio_emb_dim", "action_emb_dim",
    "pred_depth", "pred_heads", "pred_mlp_dim",
)
_NON_NEGATIVE = ("lambda_align", "lambda_rec", "lambda_sdyn", "l1_g", "muzero_bc_weight")


@dataclass(frozen=True)
class ModelConfig:
    """Architecture and loss settings of a :class:`~tcwm_gym.world_model.model.WorldModel`."""

    method: Literal["tcwm", "dinowm", "muzero"] = "tcwm"
    """World model: tcwm (paper), dinowm (predictor on the frozen tokens), muzero (offline, App. A.3)."""
    num_hist: int = 3
    """History length H: frames the predictor sees (frame t predicts t+1)."""
    frameskip: int = 5
    """Env steps per model step; the model embeds the frameskip-concatenated actions."""
    d_z: int = 64
    """Width of the per-patch latent z = q(x) (tcwm, muzero)."""
    d_s: int = 16
    """Output width of g_phi: an upper bound on the task-centric block z^s (tcwm)."""
    projector: Literal["linear", "mlp", "random"] = "linear"
    """Latent encoder q: linear (paper), mlp (2 layers, hidden 128), random (fixed, RP ablation); ignored by dinowm."""
    proprio_emb_dim: int = 16
    """Width of the trainable proprio embedding W_p s^p tiled onto every patch."""
    action_emb_dim: int = 8
    """Width of the linear embedding of the frameskip-concatenated action, tiled per patch."""
    pred_depth: int = 4
    """Number of transformer blocks in the predictor."""
    pred_heads: int = 4
    """Attention heads in the predictor; must divide the predictor width."""
    pred_mlp_dim: int = 256
    """Hidden width of the predictor's feed-forward blocks."""
    pred_dim: int | None = None
    """Predictor width; None = its input width (d_z + action_emb_dim; token_dim + proprio_emb_dim + action_emb_dim for dinowm)."""
    dropout: float = 0.0
    """Dropout inside the predictor (attention and MLP)."""
    causal: bool = True
    """Frame-causal attention mask in the predictor (DINO-WM: 0.92 vs 0.08 success without it)."""
    tau: float = 0.1
    """InfoNCE temperature of L_align."""
    lambda_align: float = 0.1
    """Weight of L_align (InfoNCE + L1 on g_phi)."""
    lambda_rec: float = 1.0
    """Weight of the embedding-reconstruction loss L_rec."""
    lambda_sdyn: float = 1.0
    """Weight of the proprio-prediction loss L^s_dyn."""
    zs_select: Literal["group", "l1", "slice"] = "group"
    """How z^s is chosen: group (L2,1 column penalty on W_g by a proximal step), l1 (elementwise, in the loss), slice (first d_s dims)."""
    l1_g: float = 5.0
    """Sparsity strength on g_phi: the L2,1 weight (group, per unit LR) or the L1 weight (l1, added inside L_align)."""
    use_rec: bool = True
    """Train the embedding decoder L_rec (off = 'w/o L_rec' ablation; tcwm only)."""
    use_align: bool = True
    """Train the InfoNCE alignment L_align (off = 'w/o L_align' ablation; tcwm only)."""
    use_sdyn: bool = True
    """Train the proprio head L^s_dyn (off = 'w/o L^s_dyn' ablation; tcwm only)."""
    detach_target: bool = False
    """Stop-gradient on the L^z_dyn target q(x_{t+1}) for tcwm (official code: not detached; dinowm/muzero always detach)."""
    muzero_bc_weight: float = 0.25
    """Weight of the behaviour-cloning policy loss of the muzero baseline."""

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"method={self.method!r} is unknown; use one of {METHODS}")
        if self.projector not in PROJECTORS:
            raise ValueError(f"projector={self.projector!r} is unknown; use one of {PROJECTORS}")
        for name in _POSITIVE_INTS:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name}={v!r} must be a positive int")
        if self.pred_dim is not None:
            if isinstance(self.pred_dim, bool) or not isinstance(self.pred_dim, int) or self.pred_dim < 1:
                raise ValueError(f"pred_dim={self.pred_dim!r} must be a positive int or None")
            if self.pred_dim % self.pred_heads:
                raise ValueError(f"pred_dim={self.pred_dim} must be divisible by pred_heads={self.pred_heads}")
        if self.zs_select not in ("group", "l1", "slice"):
            raise ValueError(f"zs_select={self.zs_select!r} is unknown; use 'group', 'l1' or 'slice'")
        if self.d_s > self.d_z:
            raise ValueError(f"d_s={self.d_s} must be <= d_z={self.d_z}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout={self.dropout} must be in [0, 1)")
        if not self.tau > 0.0:
            raise ValueError(f"tau={self.tau} must be > 0")
        for name in _NON_NEGATIVE:
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"{name}={getattr(self, name)} must be >= 0")
        if self.method == "muzero" and self.projector == "random":
            # MuZero's representation is the learned projector; a frozen one leaves only the BC head.
            raise ValueError("projector='random' is not supported with method='muzero'; use 'linear' or 'mlp'")

    @property
    def active_terms(self) -> tuple[str, ...]:
        """Names of the loss terms this configuration trains (keys of ``WorldModel.loss``)."""
        if self.method == "dinowm":
            return ("z_dyn",)
        if self.method == "muzero":
            return ("z_dyn", "bc")
        terms = ["z_dyn"]
        if self.use_sdyn:
            terms.append("s_dyn")
        if self.use_align:
            terms.append("align")
        if self.use_rec:
            terms.append("rec")
        return tuple(terms)

    def replace(self, **changes: Any) -> "ModelConfig":
        """Return a copy with ``changes`` applied (validated again)."""
        return dataclasses.replace(self, **changes)


# "paper": paper §2.2/§3 + official code (MinghaoFu/TC-WM conf/train_tcwm.yaml: projected_dim 256,
# alignment_dim 64, proprio_emb_dim 64, action_emb_dim 32, alignment_temperature 0.01,
# alignment_loss_weight 0.1, linear projector as in the paper's ablation) and DINO-WM's ViT predictor
# (conf/predictor/vit.yaml: depth 6, heads 16, mlp_dim 2048, dropout 0.1; num_hist 3, frameskip 5).
PROFILES: dict[str, ModelConfig] = {
    "cpu": ModelConfig(),
    "paper": ModelConfig(
        d_z=256, d_s=64, projector="linear", proprio_emb_dim=64, action_emb_dim=32,
        pred_depth=6, pred_heads=16, pred_mlp_dim=2048, dropout=0.1, tau=0.01,
        lambda_align=0.1, lambda_rec=1.0, lambda_sdyn=1.0, num_hist=3, frameskip=5,
    ),
}


def get_profile(name: str = "cpu", **overrides: Any) -> ModelConfig:
    """Return the named profile with ``overrides`` applied.

    Raises:
        ValueError: ``name`` is not a profile.
    """
    if name not in PROFILES:
        raise ValueError(f"unknown model profile {name!r}; use one of {sorted(PROFILES)}")
    return dataclasses.replace(PROFILES[name], **overrides) if overrides else PROFILES[name]
