"""DINOv2 ViT-S/14, the paper's default encoder, loaded from local files only.

Nothing is ever downloaded. The weights are looked up, in this order:

1. ``path``: a folder with ``config.json`` + ``model.safetensors`` (a Hugging Face
   snapshot, loaded with ``transformers``), or a clone of ``facebookresearch/dinov2``
   (has ``hubconf.py``; its checkpoint must already be in torch.hub's cache);
2. the Hugging Face cache (``facebook/dinov2-small``, ``local_files_only=True``);
3. torch.hub's cache (``<hub dir>/facebookresearch_dinov2_main`` plus
   ``<hub dir>/checkpoints/dinov2_vits14_pretrain.pth``).

``transformers`` is an optional dependency (``pip install tcwm-gym[dinov2]``) and is
imported only here, only when needed. Tokens are the final-layer-normed patch tokens:
``last_hidden_state[:, 1:]`` (Hugging Face) or ``x_norm_patchtokens`` (torch.hub),
``(input_size / 14)**2`` of them (224 px -> 16x16 = 256 tokens of 384 channels).

Example (on a machine that has the weights)::

    enc = load_dinov2(path="~/models/dinov2-small")
    tokens = enc.encode(frames)  # (B, 256, 384)
"""

from __future__ import annotations

import importlib.util
import json
import logging
import os
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import torch
from torch import nn

from tcwm_gym.encoders.base import EncoderInfo, FrozenEncoder, sha256_prefix
from tcwm_gym.errors import WeightsNotFoundError

__all__ = ["DINOV2_VARIANTS", "Dinov2Encoder", "describe_dinov2", "load_dinov2", "weights_howto"]

log = logging.getLogger(__name__)

# name -> (Hugging Face id, torch.hub entry point, token dim)
DINOV2_VARIANTS: dict[str, tuple[str, str, int]] = {
    "dinov2-vits14": ("facebook/dinov2-small", "dinov2_vits14", 384),
    "dinov2-vitb14": ("facebook/dinov2-base", "dinov2_vitb14", 768),
    "dinov2-vitl14": ("facebook/dinov2-large", "dinov2_vitl14", 1024),
    "dinov2-vitg14": ("facebook/dinov2-giant", "dinov2_vitg14", 1536),
}
PATCH = 14
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
PREPROCESSING = "resize bilinear to {size}, /255, ImageNet mean/std"
HF_WEIGHT_FILES = ("model.safetensors", "pytorch_model.bin")
HF_MODEL_TYPES = ("dinov2", "dinov2_with_registers")


def _variant(name: str) -> tuple[str, str, int]:
    if name not in DINOV2_VARIANTS:
        raise ValueError(f"unknown DINOv2 variant {name!r}; choose one of: {', '.join(DINOV2_VARIANTS)}")
    return DINOV2_VARIANTS[name]


def _check_size(input_size: int, patch: int = PATCH) -> None:
    if input_size < patch or input_size % patch:
        raise ValueError(
            f"input_size must be a positive multiple of {patch} (e.g. 224 or 112), got {input_size}"
        )


def _has_transformers() -> bool:
    return importlib.util.find_spec("transformers") is not None


def weights_howto(name: str = "dinov2-vits14") -> str:
    """One-line instructions for getting the weights onto an offline machine."""
    hf_id = _variant(name)[0]
    msg = (
        f"on a machine with internet run `pip install transformers huggingface_hub` and "
        f"`huggingface-cli download {hf_id} --local-dir DIR`, copy DIR here, then pass path=DIR "
        f"(CLI: --encoder-path DIR)"
    )
    if not _has_transformers():
        msg += "; this environment also needs `pip install transformers` (or `pip install tcwm-gym[dinov2]`)"
    return msg


def describe_dinov2(
    name: str = "dinov2-vits14", input_size: int = 224, weights: str | None = None
) -> EncoderInfo:
    """Return the :class:`EncoderInfo` of :func:`load_dinov2` without loading anything."""
    hf_id, _, dim = _variant(name)
    _check_size(input_size)
    side = input_size // PATCH
    return EncoderInfo(
        name=name,
        input_size=input_size,
        grid=(side, side),
        dim=dim,
        preprocessing=PREPROCESSING.format(size=input_size),
        weights=weights or hf_id,
        layer="last_hidden_state[:, 1:] (final-norm patch tokens)",
    )


class Dinov2Encoder(FrozenEncoder):
    """Frozen DINOv2 backbone (a ``transformers`` ``Dinov2Model`` or a torch.hub ViT)."""

    def __init__(self, backbone: nn.Module, kind: str, info: EncoderInfo):
        if kind not in ("hf", "hub"):
            raise ValueError(f"kind must be 'hf' or 'hub', got {kind!r}")
        super().__init__(info)
        self.backbone = backbone
        self.kind = kind
        # Skip the CLS token and any register tokens (dinov2-with-registers checkpoints).
        config = getattr(backbone, "config", None)
        self._skip = 1 + int(getattr(config, "num_register_tokens", 0) or 0)
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1) * 255.0, persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1) * 255.0, persistent=False)
        self.freeze()

    @classmethod
    def from_hf_model(
        cls, model: nn.Module, name: str = "dinov2-vits14", input_size: int = 224, weights: str = "in-memory"
    ) -> "Dinov2Encoder":
        """Wrap an already built ``transformers`` ``Dinov2Model`` (any size)."""
        patch = int(model.config.patch_size)
        _check_size(input_size, patch)
        side = input_size // patch
        info = EncoderInfo(
            name=name,
            input_size=input_size,
            grid=(side, side),
            dim=int(model.config.hidden_size),
            preprocessing=PREPROCESSING.format(size=input_size),
            weights=weights,
            layer="last_hidden_state[:, 1:] (final-norm patch tokens)",
        )
        return cls(model, "hf", info)

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std

    def forward_tokens(self, x: torch.Tensor) -> torch.Tensor:
        x = x.contiguous()
        if self.kind == "hf":
            return self.backbone(pixel_values=x).last_hidden_state[:, self._skip :]
        return self.backbone.forward_features(x)["x_norm_patchtokens"]


@contextmanager
def _quiet_transformers() -> Iterator[None]:
    """Silence transformers' per-load progress bar and load report (errors still raise)."""
    from transformers.utils import logging as hf_logging

    verbosity, bar = hf_logging.get_verbosity(), hf_logging.is_progress_bar_enabled()
    hf_logging.set_verbosity_error()
    hf_logging.disable_progress_bar()
    try:
        yield
    finally:
        hf_logging.set_verbosity(verbosity)
        if bar:
            hf_logging.enable_progress_bar()


def _load_hf(source: str | Path, cache_dir: str | None = None) -> nn.Module:
    from transformers import AutoModel  # optional dependency, imported lazily

    with _quiet_transformers():
        model, loading = AutoModel.from_pretrained(str(source), local_files_only=True, cache_dir=cache_dir,
                                                   output_loading_info=True)
    # transformers fills weights missing from the file with random values and only logs it:
    # a frozen encoder built that way would silently give meaningless tokens.
    missing = list(loading.get("missing_keys") or []) + list(loading.get("mismatched_keys") or [])
    if missing:
        raise ValueError(f"{len(missing)} tensors are missing or mis-shaped in the weights file (e.g. {missing[0]})")
    return model


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return (text[0] if text else type(exc).__name__)[:200]


def _load_hf_folder(path: Path, name: str) -> nn.Module:
    """Load a local snapshot folder, turning every way it can be broken into one clear error."""
    try:
        model_type = json.loads((path / "config.json").read_text()).get("model_type")
    except (OSError, ValueError, AttributeError):
        raise WeightsNotFoundError(
            f"DINOv2 folder {path}: config.json is not a JSON object; {weights_howto(name)}"
        ) from None
    if model_type not in HF_MODEL_TYPES:
        what = f"a {model_type!r} model" if model_type else "a config.json without model_type"
        raise WeightsNotFoundError(f"DINOv2 folder {path} holds {what}, not DINOv2; {weights_howto(name)}")
    try:
        return _load_hf(path)
    except Exception as exc:  # noqa: BLE001 - transformers/safetensors raise many types for a bad file
        raise WeightsNotFoundError(
            f"DINOv2 folder {path} could not be loaded ({_first_line(exc)}); {weights_howto(name)}"
        ) from None


def _hub_dir(hub_dir: str | os.PathLike | None) -> Path:
    return Path(hub_dir).expanduser() if hub_dir is not None else Path(torch.hub.get_dir())


def _hub_checkpoint(hub_name: str, hub_dir: str | os.PathLike | None = None) -> Path:
    return _hub_dir(hub_dir) / "checkpoints" / f"{hub_name}_pretrain.pth"


def _load_hub(repo_dir: Path, hub_name: str, hub_dir: str | os.PathLike | None = None) -> nn.Module:
    # The hubconf fetches the checkpoint through torch.hub's cache; refuse if it would download.
    ckpt = _hub_checkpoint(hub_name, hub_dir)
    if not ckpt.is_file():
        raise FileNotFoundError(
            f"DINOv2 checkpoint {ckpt} is missing (torch.hub would download it); {weights_howto()}"
        )
    previous = torch.hub.get_dir()
    torch.hub.set_dir(str(ckpt.parent.parent))
    try:
        return torch.hub.load(str(repo_dir), hub_name, source="local", pretrained=True)
    finally:
        torch.hub.set_dir(previous)


def _from_folder(path: Path, name: str, hub_dir: str | os.PathLike | None = None) -> tuple[nn.Module, str, str]:
    hf_id, hub_name, _ = _variant(name)
    weight_file = next((path / f for f in HF_WEIGHT_FILES if (path / f).is_file()), None)
    if (path / "config.json").is_file() and weight_file is not None:
        if not _has_transformers():
            raise ImportError(
                f"loading the DINOv2 folder {path} needs transformers: run `pip install transformers` "
                "(or `pip install tcwm-gym[dinov2]`)"
            )
        model = _load_hf_folder(path, name)
        return model, "hf", f"{path.name}/{weight_file.name} (sha256 {sha256_prefix(weight_file)})"
    if (path / "hubconf.py").is_file():
        model = _load_hub(path, hub_name, hub_dir)
        digest = sha256_prefix(_hub_checkpoint(hub_name, hub_dir))
        return model, "hub", f"{hub_name}_pretrain.pth (sha256 {digest})"
    raise FileNotFoundError(
        f"DINOv2 weights not found in {path} (need config.json + model.safetensors); {weights_howto(name)}"
    )


def _from_caches(
    name: str, hf_cache_dir: str | None, hub_dir: str | os.PathLike | None
) -> tuple[nn.Module, str, str] | None:
    hf_id, hub_name, _ = _variant(name)
    if _has_transformers():
        try:
            return _load_hf(hf_id, hf_cache_dir), "hf", f"{hf_id} (HF cache)"
        except (OSError, ValueError) as err:  # not in (or broken in) the cache: try the next place
            log.debug("DINOv2 not in the Hugging Face cache: %s", err)
    repo_dir = _hub_dir(hub_dir) / "facebookresearch_dinov2_main"
    if repo_dir.is_dir() and _hub_checkpoint(hub_name, hub_dir).is_file():
        return _load_hub(repo_dir, hub_name, hub_dir), "hub", f"{hub_name}_pretrain.pth (torch.hub cache)"
    return None


def load_dinov2(
    name: str = "dinov2-vits14",
    path: str | os.PathLike | None = None,
    input_size: int = 224,
    *,
    hf_cache_dir: str | os.PathLike | None = None,
    hub_dir: str | os.PathLike | None = None,
) -> Dinov2Encoder:
    """Load a frozen DINOv2 encoder from local files (never downloads).

    Args:
        name: variant; ``"dinov2-vits14"`` (the paper's ViT-S/14, 384-d) by default.
        path: a local Hugging Face snapshot folder or dinov2 repo clone; if given, it is
            the only place looked at.
        input_size: side of the square input, a multiple of 14 (224 -> 256 tokens).
        hf_cache_dir: Hugging Face cache to search instead of the default one.
        hub_dir: torch.hub directory to search instead of ``torch.hub.get_dir()``.

    Raises:
        FileNotFoundError: if no weights are found, or a folder's are unreadable
            (:class:`~tcwm_gym.errors.WeightsNotFoundError`; the message says how to get them).
        ImportError: if ``path`` is a Hugging Face folder but transformers is missing.
        ValueError: for an unknown variant or an input size not a multiple of 14.
    """
    _variant(name)
    _check_size(input_size)
    if path is not None:
        folder = Path(path).expanduser()
        if not folder.is_dir():
            raise FileNotFoundError(f"DINOv2 weights folder {folder} does not exist; {weights_howto(name)}")
        found: tuple[nn.Module, str, str] | None = _from_folder(folder, name, hub_dir)
    else:
        found = _from_caches(name, None if hf_cache_dir is None else str(hf_cache_dir), hub_dir)
    if found is None:
        raise FileNotFoundError(f"DINOv2 weights not found in any local cache; {weights_howto(name)}")
    backbone, kind, weights = found
    info = describe_dinov2(name, input_size, weights=weights)
    dim = int(backbone.config.hidden_size) if kind == "hf" else int(backbone.embed_dim)
    if dim != info.dim:
        raise ValueError(
            f"the weights found ({weights}) have {dim}-d tokens, not {info.dim} as {name!r} needs; "
            "pass the matching name"
        )
    return Dinov2Encoder(backbone, kind, info)
