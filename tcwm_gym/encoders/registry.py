"""Look up the frozen encoders by name; modules are imported only when used."""

from __future__ import annotations

import importlib
import re
from typing import Any, Callable, Mapping

from tcwm_gym.encoders.base import EncoderInfo, FrozenEncoder
from tcwm_gym.encoders.onnx_backend import BACKENDS, check_backend, with_backend

__all__ = [
    "BACKENDS",
    "ENCODERS",
    "DEFAULT_ENCODER",
    "encoder_names",
    "load_encoder",
    "describe_encoder",
    "load_encoder_from_info",
    "weights_kwargs",
]

DEFAULT_ENCODER = "efficientnet-lite0"

# name -> ("module:loader", "module:describer"); both take the same keyword arguments
# except the weight location (weights_path / path), which describers ignore.
ENCODERS: dict[str, tuple[str, str]] = {
    "efficientnet-lite0": (
        "tcwm_gym.encoders.efficientnet_lite:load_efficientnet_lite0",
        "tcwm_gym.encoders.efficientnet_lite:describe_efficientnet_lite0",
    ),
    "dinov2-vits14": (
        "tcwm_gym.encoders.dinov2:load_dinov2",
        "tcwm_gym.encoders.dinov2:describe_dinov2",
    ),
    "random": (
        "tcwm_gym.encoders.random_encoder:load_random_encoder",
        "tcwm_gym.encoders.random_encoder:describe_random_encoder",
    ),
}
_WEIGHT_KWARGS = ("weights_path", "path")
_NOT_DESCRIBED = _WEIGHT_KWARGS + ("backend",)


def encoder_names() -> list[str]:
    """Return the registered encoder names, the default first."""
    return list(ENCODERS)


def _resolve(name: str, which: int) -> Callable[..., Any]:
    key = name.lower()
    if key not in ENCODERS:
        raise ValueError(f"unknown encoder {name!r}; choose one of: {', '.join(ENCODERS)}")
    module, fn = ENCODERS[key][which].split(":")
    return getattr(importlib.import_module(module), fn)


def _with_name(name: str, kwargs: dict[str, Any]) -> dict[str, Any]:
    # The DINOv2 functions take the variant as ``name``; pass the registry name on.
    return {"name": name.lower(), **kwargs} if name.lower().startswith("dinov2") else kwargs


def weights_kwargs(name: str, location: str | None) -> dict[str, Any]:
    """The loader keyword for a local weights location: DINOv2 takes a folder (``path=``),
    EfficientNet-Lite0 a file (``weights_path=``); ``{}`` when ``location`` is None.

    Raises:
        ValueError: a location for the ``random`` encoder, which has no weights.
    """
    if not location:
        return {}
    key = name.lower()
    if key == "random":
        raise ValueError("the random encoder has no weights file; drop the encoder path")
    return {"path" if key.startswith("dinov2") else "weights_path": str(location)}


def load_encoder(name: str = DEFAULT_ENCODER, backend: str = "torch", **kwargs: Any) -> FrozenEncoder:
    """Build a frozen encoder by name.

    Args:
        name: one of :func:`encoder_names` (case-insensitive).
        backend: ``"torch"`` (default) or ``"onnxruntime"`` (the same network exported to
            ONNX once and cached; faster on CPU, same tokens to ~1e-5).
        **kwargs: passed to the loader, e.g. ``layer="stride16", input_size=64`` for
            ``efficientnet-lite0``, ``path=DIR`` for ``dinov2-vits14``, ``dim=..., seed=...``
            for ``random``.

    Raises:
        ValueError: for an unknown name or backend (the message lists the valid ones).
        FileNotFoundError: if the encoder's weights are missing (the message says how to get them).
        ImportError: ``backend="onnxruntime"`` without onnxruntime installed (the message says how).
    """
    check_backend(backend)
    return with_backend(_resolve(name, 0)(**_with_name(name, kwargs)), backend)


def describe_encoder(name: str = DEFAULT_ENCODER, **kwargs: Any) -> EncoderInfo:
    """Return the :class:`EncoderInfo` an encoder would have, without loading weights.

    Takes the same arguments as :func:`load_encoder`; weight locations are ignored and
    ``weights`` names the expected file rather than a measured hash.
    """
    kw = {k: v for k, v in kwargs.items() if k not in _NOT_DESCRIBED}
    return _resolve(name, 1)(**_with_name(name, kw))


def load_encoder_from_info(info: EncoderInfo | Mapping[str, Any], **kwargs: Any) -> FrozenEncoder:
    """Rebuild the encoder a checkpoint was trained with, from its stored info.

    Args:
        info: an :class:`EncoderInfo` or its :meth:`~EncoderInfo.to_dict`.
        **kwargs: weight locations (``weights_path=`` / ``path=``) for this machine and
            ``backend=`` (see :func:`load_encoder`).

    Raises:
        ValueError: if the rebuilt encoder's token shape differs from the stored one.
    """
    info = info if isinstance(info, EncoderInfo) else EncoderInfo.from_dict(info)
    kw: dict[str, Any] = {"input_size": info.input_size, **kwargs}
    if info.name == "efficientnet-lite0":
        kw.setdefault("layer", info.layer)
    elif info.name == "random":
        match = re.fullmatch(r"random\(seed=(\d+)\)", info.weights)
        kw.update(dim=info.dim, grid=info.grid[0], seed=int(match.group(1)) if match else 0)
    enc = load_encoder(info.name, **kw)
    if (enc.info.grid, enc.info.dim) != (info.grid, info.dim):
        raise ValueError(
            f"encoder {info.name!r} now gives {enc.info.grid} x {enc.info.dim} tokens but the checkpoint "
            f"expects {info.grid} x {info.dim}; pass the matching input_size/layer"
        )
    return enc
