"""Frozen visual encoders: uint8 frames -> patch tokens ``(B, N, D)``.

``efficientnet-lite0`` (offline default, weights from PyPI), ``dinov2-vits14`` (the
paper's default, local weights only) and ``random`` (a seeded random conv net), each
on the ``torch`` or the ``onnxruntime`` backend (``load_encoder(name, backend=...)``).

Example:
    >>> from tcwm_gym.encoders import encoder_names, describe_encoder
    >>> encoder_names()
    ['efficientnet-lite0', 'dinov2-vits14', 'random']
    >>> describe_encoder("efficientnet-lite0", layer="stride16", input_size=64).grid
    (4, 4)
"""

from tcwm_gym.encoders.base import EncoderInfo, FrozenEncoder
from tcwm_gym.encoders.registry import (
    BACKENDS,
    DEFAULT_ENCODER,
    ENCODERS,
    describe_encoder,
    encoder_names,
    load_encoder,
    load_encoder_from_info,
    weights_kwargs,
)

__all__ = [
    "BACKENDS",
    "DEFAULT_ENCODER",
    "ENCODERS",
    "EncoderInfo",
    "FrozenEncoder",
    "describe_encoder",
    "encoder_names",
    "load_encoder",
    "load_encoder_from_info",
    "weights_kwargs",
]
