"""The frozen-encoder interface: uint8 frames in, patch tokens ``(B, N, D)`` out.

Every visual encoder of the package (EfficientNet-Lite0, DINOv2, a random conv net)
is a :class:`FrozenEncoder`. It owns its preprocessing, never trains (parameters have
``requires_grad=False`` and the module is pinned to eval mode) and describes itself
with an :class:`EncoderInfo` that checkpoints store, so a world model always knows
which token map it was trained on.

Example:
    >>> import numpy as np
    >>> from tcwm_gym.encoders import load_encoder
    >>> enc = load_encoder("random")
    >>> frames = np.zeros((2, 128, 128, 3), dtype=np.uint8)
    >>> enc.encode(frames).shape
    torch.Size([2, 16, 320])
"""

from __future__ import annotations

import abc
import hashlib
import math
import os
from dataclasses import asdict, dataclass
from typing import Any, Mapping

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

__all__ = [
    "EncoderInfo",
    "FrozenEncoder",
    "as_uint8_batch",
    "conv_out_size",
    "resize_batch",
    "sha256_prefix",
]


@dataclass(frozen=True)
class EncoderInfo:
    """Self-description of a frozen encoder and of the token map it emits."""

    name: str
    """Registry name, e.g. ``"efficientnet-lite0"`` (see :func:`encoder_names`)."""
    input_size: int
    """Side length in pixels of the square image the network sees."""
    grid: tuple[int, int]
    """``(h, w)`` of the token map; tokens are ordered row-major over it."""
    dim: int
    """Channels per token ``D``."""
    preprocessing: str
    """Short human-readable recipe, e.g. ``"resize bilinear to 128, (uint8-127)/128"``."""
    weights: str
    """Weights identity: file name + sha256 prefix, a hub id, or ``"random(seed=S)"``."""
    layer: str
    """Which feature map the tokens come from (e.g. ``"stride32"``)."""

    @property
    def num_tokens(self) -> int:
        """Number of tokens ``N = h * w``."""
        return self.grid[0] * self.grid[1]

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-friendly dict (grid as a list) for checkpoints."""
        d = asdict(self)
        d["grid"] = list(self.grid)
        d["num_tokens"] = self.num_tokens
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "EncoderInfo":
        """Inverse of :meth:`to_dict` (extra keys such as ``num_tokens`` are ignored)."""
        return cls(
            name=str(d["name"]),
            input_size=int(d["input_size"]),
            grid=(int(d["grid"][0]), int(d["grid"][1])),
            dim=int(d["dim"]),
            preprocessing=str(d["preprocessing"]),
            weights=str(d["weights"]),
            layer=str(d["layer"]),
        )


def as_uint8_batch(frames: Any) -> torch.Tensor:
    """Validate frames and return a uint8 torch tensor ``(B, H, W, 3)``.

    Accepts numpy arrays or torch tensors of dtype uint8 and shape ``(H, W, 3)`` or
    ``(B, H, W, 3)``; a single frame becomes a batch of one.

    Raises:
        ValueError: for any other type, dtype or shape.
    """
    if isinstance(frames, np.ndarray):
        if frames.dtype != np.uint8:
            raise ValueError(
                f"frames must be uint8 (B, H, W, 3) or (H, W, 3), got dtype {frames.dtype}; "
                "convert with frames.astype(np.uint8)"
            )
        t = torch.from_numpy(np.ascontiguousarray(frames))
    elif isinstance(frames, torch.Tensor):
        if frames.dtype != torch.uint8:
            raise ValueError(
                f"frames must be uint8 (B, H, W, 3) or (H, W, 3), got dtype {frames.dtype}; "
                "convert with frames.to(torch.uint8)"
            )
        t = frames
    else:
        raise ValueError(
            f"frames must be a uint8 numpy array or torch tensor (B, H, W, 3), got {type(frames).__name__}"
        )
    if t.ndim == 3:
        t = t.unsqueeze(0)
    if t.ndim != 4 or t.shape[-1] != 3:
        raise ValueError(
            f"frames must have shape (B, H, W, 3) or (H, W, 3) (channels last, RGB), "
            f"got {tuple(frames.shape)}"
        )
    return t


def resize_batch(x: torch.Tensor, size: int) -> torch.Tensor:
    """Bilinearly resize a float batch ``(B, 3, H, W)`` to ``(B, 3, size, size)``.

    Antialiasing is on when shrinking so that small renders of large frames do not
    alias (it is a no-op cost when the frames already have the right size).
    """
    h, w = x.shape[-2:]
    if h == size and w == size:
        return x
    shrink = h > size or w > size
    return F.interpolate(x, size=(size, size), mode="bilinear", align_corners=False, antialias=shrink)


class FrozenEncoder(nn.Module, abc.ABC):
    """Base class of the frozen visual encoders.

    Subclasses implement :meth:`normalize` (float pixels in ``[0, 255]`` -> network
    input) and :meth:`forward_tokens` (network input -> ``(B, N, D)``), build their
    network and finally call :meth:`freeze`.
    """

    info: EncoderInfo
    backend = "torch"
    """Which runtime computes the tokens (see :mod:`tcwm_gym.encoders.onnx_backend`)."""
    memory_format = torch.channels_last
    """Layout of the prepared batch; channels-last is what oneDNN's CPU convolutions want."""

    def __init__(self, info: EncoderInfo) -> None:
        super().__init__()
        self.info = info

    # -- to implement -----------------------------------------------------------
    @abc.abstractmethod
    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        """Map float pixels ``(B, 3, S, S)`` in ``[0, 255]`` to the network's input."""

    @abc.abstractmethod
    def forward_tokens(self, x: torch.Tensor) -> torch.Tensor:
        """Map a normalised batch ``(B, 3, S, S)`` to tokens ``(B, N, D)``."""

    # -- frozen-module plumbing -------------------------------------------------
    def freeze(self) -> "FrozenEncoder":
        """Disable gradients for every parameter and switch to eval mode."""
        self.requires_grad_(False)
        super().train(False)
        return self

    def train(self, mode: bool = True) -> "FrozenEncoder":
        """Stay in eval mode whatever ``mode`` says: BatchNorm statistics and dropout
        must never change in a frozen encoder (a parent's ``.train()`` reaches here)."""
        return super().train(False)

    @property
    def device(self) -> torch.device:
        """Device of the encoder's weights (CPU unless moved)."""
        for p in self.parameters():
            return p.device
        for b in self.buffers():
            return b.device
        return torch.device("cpu")

    def to_dict(self) -> dict[str, Any]:
        """Return ``info`` as a dict, for checkpoints."""
        return self.info.to_dict()

    # -- public API ---------------------------------------------------------------
    def prepare(self, frames: Any, size: int | None = None) -> torch.Tensor:
        """Validate, resize and normalise frames into the network's input batch."""
        t = as_uint8_batch(frames).to(self.device)
        x = t.permute(0, 3, 1, 2).float()
        x = resize_batch(x, size or self.info.input_size)
        x = self.normalize(x)
        return x.contiguous(memory_format=self.memory_format)

    def encode(self, frames: Any) -> torch.Tensor:
        """Encode uint8 RGB frames into patch tokens.

        Args:
            frames: uint8 numpy array or torch tensor ``(B, H, W, 3)`` or ``(H, W, 3)``
                (a single frame gives ``B = 1``); any size, resized to ``info.input_size``.

        Returns:
            float32 tensor ``(B, N, D)`` with ``N = info.num_tokens``, ``D = info.dim``;
            it has no ``grad_fn`` and is an ordinary (non-inference) tensor, so it can
            feed trainable layers directly.

        Raises:
            ValueError: if ``frames`` is not uint8 with shape ``(B, H, W, 3)``/``(H, W, 3)``.
        """
        x = self.prepare(frames)
        if x.shape[0] == 0:
            return torch.zeros((0, self.info.num_tokens, self.info.dim), dtype=torch.float32)
        with torch.inference_mode():
            tokens = self.forward_tokens(x).float().contiguous()
        # Inference tensors cannot be saved for backward; a clone outside inference
        # mode is an ordinary tensor (still without grad_fn) that training code can use.
        return tokens.clone()

    def encode_batched(self, frames: np.ndarray, batch_size: int = 64) -> np.ndarray:
        """Encode a large uint8 array chunk by chunk.

        Args:
            frames: uint8 ``(B, H, W, 3)`` (numpy, or anything :meth:`encode` accepts).
            batch_size: frames per forward pass.

        Returns:
            float32 numpy array ``(B, N, D)``.
        """
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        t = as_uint8_batch(frames)
        out = np.empty((t.shape[0], self.info.num_tokens, self.info.dim), dtype=np.float32)
        for start in range(0, t.shape[0], batch_size):
            chunk = t[start : start + batch_size]
            out[start : start + chunk.shape[0]] = self.encode(chunk).cpu().numpy()
        return out

    def forward(self, frames: Any) -> torch.Tensor:  # noqa: D102 - same as encode
        return self.encode(frames)

    def extra_repr(self) -> str:
        i = self.info
        return f"name={i.name}, layer={i.layer}, input_size={i.input_size}, tokens={i.num_tokens}x{i.dim}"


def conv_out_size(size: int, strides: list[int]) -> int:
    """Spatial size after a chain of TF-"SAME" convolutions: ``ceil(size / s)`` each."""
    for s in strides:
        size = math.ceil(size / s)
    return size


def sha256_prefix(path: str | os.PathLike, n: int = 8) -> str:
    """First ``n`` hex digits of a file's sha256 (identifies weights in ``EncoderInfo``)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()[:n]
