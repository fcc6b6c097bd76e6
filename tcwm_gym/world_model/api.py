"""The user-facing world model: frames in, latents out, imagination in latent space.

Example:
    >>> wm = load_world_model("runs/wall-tcwm-s0/best.safetensors")       # doctest: +SKIP
    >>> z = wm.encode(frames, proprio)              # (B, N, d_z)           # doctest: +SKIP
    >>> futures = wm.rollout(z[:, None], actions)   # (B, K, N, d_z)        # doctest: +SKIP
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from tcwm_gym.encoders.base import FrozenEncoder
from tcwm_gym.errors import CheckpointError
from tcwm_gym.world_model.checkpoint import read_checkpoint
from tcwm_gym.world_model.config import ModelConfig
from tcwm_gym.world_model.heads import VisualDecoder
from tcwm_gym.world_model.model import WorldModel
from tcwm_gym.world_model.windows import Normalizer

__all__ = ["TCWMWorldModel", "load_world_model", "build_model"]

VIS_PREFIX = "visual_decoder."


def build_model(header: dict[str, Any]) -> WorldModel:
    """An untrained :class:`WorldModel` with the architecture a checkpoint header describes."""
    return WorldModel(ModelConfig(**header["model"]), token_dim=int(header["token_dim"]),
                      num_tokens=int(header["num_tokens"]), proprio_dim=int(header["proprio_dim"]),
                      action_dim=int(header["action_dim"]))


class TCWMWorldModel:
    """A trained world model with its frozen encoder and normalisation, in eval mode.

    Actions given to :meth:`predict` / :meth:`rollout` are *env* actions in ``[-1, 1]``,
    grouped per model step: ``(..., frameskip * action_dim)``; proprio is raw. The
    normalisation the model was trained with is applied here.

    Args:
        model: the trained network.
        header: the checkpoint header.
        encoder: the frozen encoder that produced the training tokens.
        visual_decoder: optional decoder from embeddings to pixels (visualisation only).
    """

    def __init__(self, model: WorldModel, header: dict[str, Any], encoder: FrozenEncoder | None,
                 visual_decoder: VisualDecoder | None = None) -> None:
        self.model = model.eval()
        self.header = header
        self.encoder = encoder
        self.visual_decoder = visual_decoder.eval() if visual_decoder is not None else None
        self.proprio_norm = Normalizer.from_dict(header["proprio_norm"])
        self.action_norm = Normalizer.from_dict(header["action_norm"])
        self.device = next(model.parameters()).device
        for p in self.model.parameters():
            p.requires_grad_(False)

    # -- facts -------------------------------------------------------------------
    @property
    def cfg(self) -> ModelConfig:
        return self.model.cfg

    @property
    def task(self) -> str:
        return str(self.header["task"])

    @property
    def task_options(self) -> dict[str, Any]:
        """Task constructor options the training data was collected with (e.g. PointMaze ``substeps``)."""
        return dict(self.header.get("task_options") or {})

    @property
    def method(self) -> str:
        return self.cfg.method

    @property
    def latent_dim(self) -> int:
        """Channels per latent token (d_z; for dinowm the joint embedding width)."""
        return int(self.model.latent_dim)

    @property
    def num_tokens(self) -> int:
        return int(self.header["num_tokens"])

    @property
    def action_dim(self) -> int:
        """Env action dim (one env step)."""
        return int(self.header["action_dim"])

    @property
    def frameskip(self) -> int:
        return int(self.cfg.frameskip)

    @property
    def task_dims(self) -> np.ndarray:
        """Indices of the z^s block selected by the L1-sparse alignment head (empty without one)."""
        return np.asarray(self.header.get("task_dims", []), dtype=np.int64)

    # -- encoding ------------------------------------------------------------------
    @torch.inference_mode()
    def encode(self, frames: Any, proprio: Any) -> Tensor:
        """Latents of frames: uint8 ``(B, H, W, 3)`` (or one frame) + raw proprio ``(B, P)`` -> ``(B, N, d)``."""
        if self.encoder is None:
            raise CheckpointError("this world model was loaded without an encoder; pass encoder= to load_world_model")
        tokens = self.encoder.encode(frames).to(self.device)
        return self.encode_tokens(tokens, proprio)

    @torch.inference_mode()
    def encode_tokens(self, tokens: Tensor, proprio: Any) -> Tensor:
        """Latents of precomputed encoder tokens ``(B, N, D)`` + raw proprio ``(B, P)``."""
        p = torch.as_tensor(np.asarray(proprio, dtype=np.float32), device=self.device)
        if p.ndim == 1:
            p = p[None]
        if p.shape[-1] != self.header["proprio_dim"] or p.shape[0] != tokens.shape[0]:
            raise ValueError(
                f"proprio must be (B, {self.header['proprio_dim']}) with B={tokens.shape[0]}, got {tuple(p.shape)}"
            )
        z = self.model.encode(tokens.float()[:, None], self.proprio_norm(p)[:, None])
        return z[:, 0]

    def pooled(self, z: Tensor) -> Tensor:
        """Mean over patches: ``(..., N, d) -> (..., d)``."""
        return z.mean(dim=-2)

    # -- dynamics --------------------------------------------------------------------
    def _norm_actions(self, a: Any) -> Tensor:
        a = torch.as_tensor(np.asarray(a, dtype=np.float32) if not isinstance(a, Tensor) else a,
                            dtype=torch.float32, device=self.device)
        width = self.frameskip * self.action_dim
        if a.shape[-1] != width:
            raise ValueError(
                f"actions must end in frameskip*action_dim = {self.frameskip}*{self.action_dim} = {width}, "
                f"got {tuple(a.shape)}"
            )
        shape = a.shape
        a = self.action_norm(a.reshape(*shape[:-1], self.frameskip, self.action_dim))
        return a.reshape(shape)

    @torch.inference_mode()
    def predict(self, z_hist: Tensor, a_hist: Any) -> Tensor:
        """Next latent: ``(B, H, N, d)`` + env actions ``(B, H, fs*A)`` -> ``(B, N, d)``."""
        return self.model.predict(z_hist, self._norm_actions(a_hist))

    @torch.inference_mode()
    def rollout(self, z_hist: Tensor, actions: Any, a_hist: Any = None, return_proprio: bool = False) -> Any:
        """Open-loop imagination for a batch of action sequences.

        Args:
            z_hist: ``(B, H0, N, d)`` observed latents.
            actions: env actions ``(B, K, fs*A)``; ``actions[:, 0]`` acts at the last history frame.
            a_hist: env actions between the history frames ``(B, H0-1, fs*A)`` when ``H0 > 1``.
            return_proprio: also return raw (de-standardised) proprio predictions ``(B, K, P)``.
        """
        ah = None if a_hist is None else self._norm_actions(a_hist)
        out = self.model.rollout(z_hist, self._norm_actions(actions), a_hist=ah, return_proprio=return_proprio)
        if return_proprio:
            z, p = out
            return z, self.proprio_norm.inverse(p)
        return out

    # -- decoding ----------------------------------------------------------------------
    @torch.inference_mode()
    def decode_embedding(self, z: Tensor) -> Tensor:
        """Reconstructed frozen-encoder tokens ``(..., N, D)``."""
        return self.model.decode_embedding(z)

    @torch.inference_mode()
    def decode_image(self, z: Tensor) -> np.ndarray:
        """Frames decoded from latents, uint8 ``(..., S, S, 3)`` (visualisation only)."""
        if self.visual_decoder is None:
            raise CheckpointError("this checkpoint has no visual decoder; re-run `tcwm train` with --vis-steps > 0")
        return VisualDecoder.to_uint8(self.visual_decoder(self.decode_embedding(z))).cpu().numpy()


def load_world_model(path: str | Path, /, encoder: FrozenEncoder | None = None, load_encoder: bool = True,
                     device: str = "cpu", encoder_path: str | Path | None = None,
                     **encoder_kwargs: Any) -> TCWMWorldModel:
    """Load a checkpoint as a :class:`TCWMWorldModel` in eval mode.

    Args:
        path: a ``.safetensors`` checkpoint written by ``tcwm train`` (positional only, so that
            DINOv2's ``path=`` weights keyword can pass through ``encoder_kwargs``).
        encoder: an already loaded frozen encoder to reuse (checked against the checkpoint).
        load_encoder: load the checkpoint's encoder when ``encoder`` is not given.
        device: torch device of the model.
        encoder_path: local weights of the checkpoint's encoder (a DINOv2 folder or an
            EfficientNet ``.pth``), when not in its default place.
        **encoder_kwargs: passed to the encoder loader, e.g. ``backend="onnxruntime"`` or the
            loader's own weights keyword (``path=`` / ``weights_path=``).

    Raises:
        CheckpointError: missing, truncated, foreign or mismatching checkpoints.
        WeightsNotFoundError: the checkpoint's encoder weights are not on this machine.
        ValueError: ``encoder=`` together with options for loading one.
    """
    from tcwm_gym.encoders import load_encoder_from_info, weights_kwargs

    if encoder is not None and (encoder_path is not None or encoder_kwargs):
        raise ValueError("encoder= is an already loaded encoder: drop encoder_path= and the encoder options")
    state, header = read_checkpoint(path)
    model = build_model(header)
    vis_state = {k[len(VIS_PREFIX):]: v for k, v in state.items() if k.startswith(VIS_PREFIX)}
    wm_state = {k: v for k, v in state.items() if not k.startswith(VIS_PREFIX)}
    try:
        model.load_state_dict(wm_state)
    except RuntimeError as exc:
        raise CheckpointError(f"{path}: weights do not match the recorded architecture ({str(exc).splitlines()[0]})") from None
    vis = None
    if vis_state:
        v = header["visual_decoder"]
        vis = VisualDecoder(int(header["token_dim"]), int(header["num_tokens"]), image_size=int(v["image_size"]),
                            channels=int(v["channels"]))
        vis.load_state_dict(vis_state)
        vis.to(device)
    if encoder is not None:
        want = header["encoder"]
        got = encoder.info.to_dict()
        if (got["name"], got["grid"], got["dim"], got["layer"]) != (want["name"], want["grid"], want["dim"], want["layer"]):
            raise CheckpointError(
                f"checkpoint {path} was trained on {want['name']}/{want['layer']} tokens "
                f"{want['grid']}x{want['dim']}, not {got['name']}/{got['layer']} {got['grid']}x{got['dim']}"
            )
    elif load_encoder:
        weights = weights_kwargs(str(header["encoder"]["name"]), encoder_path and str(encoder_path))
        encoder = load_encoder_from_info(header["encoder"], **weights, **encoder_kwargs)
    return TCWMWorldModel(model.to(device), header, encoder, vis)
