"""Self-describing checkpoints: safetensors weights + a JSON header in one file.

A checkpoint records everything needed to use the model without the training run:
the model config, the encoder id with its preprocessing and token grid, the task, the
proprio/action normalisation, the latent dims and z^s selection, the package version,
the training recipe and held-out metrics. The JSON lives in the safetensors metadata
(key ``tcwm``) and is also written as a ``.json`` sidecar for people to read.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import torch

from tcwm_gym.errors import CheckpointError
from tcwm_gym.atomic import atomic_path, write_text_atomic

__all__ = ["CKPT_FORMAT", "save_checkpoint", "read_header", "read_checkpoint", "header_digest"]

CKPT_FORMAT = "tcwm-gym-checkpoint/1"


def save_checkpoint(path: str | Path, state: dict[str, torch.Tensor], header: dict[str, Any]) -> Path:
    """Write ``state`` and ``header`` atomically (temp file + rename).

    Args:
        path: destination ``.safetensors`` path.
        state: a model ``state_dict`` (tensors are made contiguous and moved to CPU).
        header: JSON-serialisable description of the model.
    """
    from safetensors.torch import save_file

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    head = dict(header, format=CKPT_FORMAT)
    tensors = {k: v.detach().to("cpu").contiguous() for k, v in state.items()}
    with atomic_path(path) as tmp:
        save_file(tensors, str(tmp), metadata={"tcwm": json.dumps(head, sort_keys=True)})
        # safetensors creates its file owner-only (0600); give it the mode any other file gets under the umask,
        # so a checkpoint shared in a group folder is readable like its .json sidecar.
        tmp.chmod(0o666 & ~_umask())
    write_text_atomic(path.with_suffix(".json"), json.dumps(head, indent=2, sort_keys=True))
    return path


def _umask() -> int:
    """The process umask, read without changing it where Linux allows (another thread may be creating files)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except OSError:
        pass
    mask = os.umask(0)  # elsewhere the only way to read it is to set it; restore at once
    os.umask(mask)
    return mask


def read_header(path: str | Path) -> dict[str, Any]:
    """Read only the JSON header of a checkpoint.

    Raises:
        CheckpointError: missing, truncated or foreign file.
    """
    from safetensors import safe_open

    path = Path(path)
    if not path.exists():
        raise CheckpointError(f"checkpoint {path} does not exist; train one with `tcwm train DATASET`")
    try:
        with safe_open(str(path), framework="pt") as f:
            meta = f.metadata() or {}
    except Exception as exc:  # safetensors raises several types for bad files
        raise CheckpointError(
            f"checkpoint {path} is truncated or not a safetensors file ({exc.__class__.__name__}); "
            "re-save or re-train it"
        ) from None
    if "tcwm" not in meta:
        raise CheckpointError(f"{path} is a safetensors file but not a tcwm-gym checkpoint (no 'tcwm' header)")
    head = json.loads(meta["tcwm"])
    if head.get("format") != CKPT_FORMAT:
        raise CheckpointError(f"{path} has checkpoint format {head.get('format')!r}, expected {CKPT_FORMAT!r}")
    return head


def read_checkpoint(path: str | Path) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Read weights and header of a checkpoint.

    Raises:
        CheckpointError: missing, truncated or foreign file.
    """
    from safetensors.torch import load_file

    head = read_header(path)
    try:
        state = load_file(str(path))
    except Exception as exc:
        raise CheckpointError(f"checkpoint {path} is corrupt ({exc.__class__.__name__}); re-train it") from None
    return state, head


def header_digest(header: dict[str, Any], length: int = 10) -> str:
    """Short sha1 of a header's JSON (sorted keys): tells two builds apart even when their sizes agree."""
    import hashlib
    import json

    return hashlib.sha1(json.dumps(header, sort_keys=True, default=str).encode()).hexdigest()[:length]
