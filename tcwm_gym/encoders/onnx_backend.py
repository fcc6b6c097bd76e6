"""Encoder backends: run a frozen encoder in torch or in ONNX Runtime.

The ``onnxruntime`` backend exports the *same* torch module (so the weights stay the
ones the torch encoder loaded, e.g. the PyPI EfficientNet-Lite0 file) to an ONNX graph
once, caches the graph on disk and runs it with ONNX Runtime. On this project's 2-core
CPU that is about 2x faster for one image and 1.5x faster at batch 64, with tokens equal
to float32 rounding (max |delta| ~1e-5). The encoder's :class:`EncoderInfo` does not
change with the backend: token caches and checkpoints made with one work with the other.

Exported graphs live in ``$TCWM_CACHE_DIR/onnx`` (default ``$XDG_CACHE_HOME/tcwm_gym/onnx``,
else ``~/.cache/tcwm_gym/onnx``), named by a hash of the encoder's info, weights, torch
version and opset, and written atomically.

Recent ONNX Runtime wheels queue usage telemetry (in ``~/.cache/Microsoft``) for upload
unless ``ORT_DISABLE_TELEMETRY`` is set before ``onnxruntime`` is first imported; importing
this module sets it to ``1`` unless the user set it already, since the package must run offline.

Example:
    >>> from tcwm_gym.encoders import load_encoder
    >>> enc = load_encoder("efficientnet-lite0", backend="onnxruntime")   # doctest: +SKIP
    >>> enc.encode(frames).shape                                          # doctest: +SKIP
    torch.Size([B, 16, 320])
"""

from __future__ import annotations

import hashlib
import importlib.util
import io
import json
import logging
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn

from tcwm_gym.atomic import write_bytes_atomic
from tcwm_gym.encoders.base import EncoderInfo, FrozenEncoder

__all__ = [
    "BACKENDS",
    "CACHE_DIR_ENV",
    "OnnxRuntimeConfig",
    "OnnxRuntimeEncoder",
    "cache_dir",
    "check_backend",
    "export_onnx",
    "graph_path",
    "to_onnxruntime",
    "with_backend",
]

log = logging.getLogger(__name__)

os.environ.setdefault("ORT_DISABLE_TELEMETRY", "1")  # read once, when onnxruntime is imported

BACKENDS = ("torch", "onnxruntime")
CACHE_DIR_ENV = "TCWM_CACHE_DIR"
"""Environment variable naming the package's cache folder (exported ONNX graphs go to ``<it>/onnx``)."""
INSTALL_HINT = "pip install 'tcwm-gym[onnx]'"


@dataclass(frozen=True)
class OnnxRuntimeConfig:
    """Options of the ``onnxruntime`` backend."""

    threads: int | None = None
    """Intra-op threads of the session (default: ``torch.get_num_threads()``, so one
    thread setting governs both backends)."""
    cache_dir: str | None = None
    """Folder of the exported graphs (default: ``cache_dir() / "onnx"``)."""
    opset: int = 17
    """ONNX opset of the export."""


def cache_dir() -> Path:
    """The package's user cache folder: ``$TCWM_CACHE_DIR``, else ``$XDG_CACHE_HOME/tcwm_gym``,
    else ``~/.cache/tcwm_gym`` (it may not exist yet)."""
    own = os.environ.get(CACHE_DIR_ENV)
    if own:
        return Path(own).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg).expanduser() if xdg else Path.home() / ".cache") / "tcwm_gym"


def check_backend(backend: str) -> str:
    """Return ``backend`` if it is one of :data:`BACKENDS`, else raise a one-line ``ValueError``."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown encoder backend {backend!r}; choose one of: {', '.join(BACKENDS)}")
    return backend


def _require(module: str) -> None:
    if importlib.util.find_spec(module) is None:
        raise ImportError(f"the onnxruntime encoder backend needs the {module} package: run `{INSTALL_HINT}`")


class _TokenGraph(nn.Module):
    """What is exported: normalised pixels -> tokens, so the graph takes float pixels in [0, 255]."""

    def __init__(self, encoder: FrozenEncoder) -> None:
        super().__init__()
        self.encoder = encoder

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.encoder.forward_tokens(self.encoder.normalize(x))


def _graph_key(encoder: FrozenEncoder, opset: int) -> str:
    # The info alone is not enough: an in-memory model or a re-fused network can share
    # an info string with different weights, so the key also hashes every tensor.
    h = hashlib.sha256()
    h.update(json.dumps(encoder.info.to_dict(), sort_keys=True).encode())
    h.update(f"{type(encoder).__name__} torch={torch.__version__} opset={opset}".encode())
    for name, t in encoder.state_dict().items():
        h.update(f"{name}:{t.dtype}:{tuple(t.shape)}".encode())
        h.update(t.detach().cpu().contiguous().reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()[:20]


def graph_path(encoder: FrozenEncoder, config: OnnxRuntimeConfig = OnnxRuntimeConfig()) -> Path:
    """Where the exported graph of ``encoder`` is (or will be) cached."""
    root = Path(config.cache_dir).expanduser() if config.cache_dir else cache_dir() / "onnx"
    return root / f"{encoder.info.name}-{encoder.info.input_size}px-{_graph_key(encoder, config.opset)}.onnx"


def export_onnx(encoder: FrozenEncoder, path: str | os.PathLike, opset: int = 17) -> Path:
    """Export ``encoder`` (normalisation + token map) to an ONNX file, atomically.

    The input is float pixels ``(B, 3, S, S)`` in ``[0, 255]`` at ``S = info.input_size``
    (batch size dynamic); the output is tokens ``(B, N, D)``.
    """
    _require("onnx")  # torch's exporter serialises through it
    size = encoder.info.input_size
    # Batch 2, not 1, so that nothing batch-dependent is traced as a constant.
    example = torch.zeros(2, 3, size, size, device=encoder.device)
    buf = io.BytesIO()
    with warnings.catch_warnings():
        # TF-"SAME" pads are Python ints computed from the input size; at a fixed size
        # they are constants, which is what the tracer warns about.
        warnings.simplefilter("ignore")
        torch.onnx.export(_TokenGraph(encoder).eval(), (example,), buf, dynamo=False, opset_version=opset,
                          input_names=["pixels"], output_names=["tokens"],
                          dynamic_axes={"pixels": {0: "batch"}, "tokens": {0: "batch"}})
    return write_bytes_atomic(path, buf.getvalue())


def _session(path: Path, threads: int) -> Any:
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    opts.log_severity_level = 3  # errors only: ORT's warnings about unused initialisers are noise here
    return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])


class OnnxRuntimeEncoder(FrozenEncoder):
    """A frozen encoder whose token map runs in an ONNX Runtime session (CPU).

    Same :class:`EncoderInfo`, ``encode`` / ``encode_batched`` contract and preprocessing
    (resize in torch; normalisation is inside the graph) as the torch encoder it came from.
    """

    backend = "onnxruntime"
    memory_format = torch.contiguous_format  # ORT reads plain C-order NCHW arrays

    def __init__(self, session: Any, info: EncoderInfo, path: Path) -> None:
        super().__init__(info)
        self.session = session
        self.graph_file = path
        self._input = session.get_inputs()[0].name
        self.freeze()

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        return x  # the exported graph normalises

    def forward_tokens(self, x: torch.Tensor) -> torch.Tensor:
        out = self.session.run(None, {self._input: x.detach().cpu().numpy()})[0]
        return torch.from_numpy(out)

    def extra_repr(self) -> str:
        return f"{super().extra_repr()}, backend=onnxruntime, graph={self.graph_file.name}"


def to_onnxruntime(encoder: FrozenEncoder, config: OnnxRuntimeConfig = OnnxRuntimeConfig()) -> OnnxRuntimeEncoder:
    """The ONNX Runtime twin of a torch ``encoder`` (exports and caches the graph on first use).

    Raises:
        ImportError: ``onnxruntime`` (or, for a first export, ``onnx``) is not installed;
            the message names the install command.
    """
    if isinstance(encoder, OnnxRuntimeEncoder):
        return encoder
    _require("onnxruntime")
    path = graph_path(encoder, config)
    threads = int(config.threads or torch.get_num_threads())
    if not path.is_file():
        log.info("exporting %s to %s", encoder.info.name, path)
        export_onnx(encoder, path, config.opset)
        return OnnxRuntimeEncoder(_session(path, threads), encoder.info, path)
    try:
        session = _session(path, threads)
    except Exception as exc:  # noqa: BLE001 - ORT raises its own classes; any failure means a bad file
        log.warning("cached ONNX graph %s is unreadable (%s); exporting it again", path, str(exc).splitlines()[0])
        export_onnx(encoder, path, config.opset)
        session = _session(path, threads)
    return OnnxRuntimeEncoder(session, encoder.info, path)


def with_backend(encoder: FrozenEncoder, backend: str | None) -> FrozenEncoder:
    """``encoder`` on ``backend`` (``None`` keeps it as it is).

    Raises:
        ValueError: an unknown backend, or ``"torch"`` for an encoder already on ONNX Runtime
            (load it again from its weights instead).
    """
    if backend is None or getattr(encoder, "backend", "torch") == check_backend(backend):
        return encoder
    if backend == "onnxruntime":
        return to_onnxruntime(encoder)
    raise ValueError(
        "this encoder runs on onnxruntime and cannot be turned back into torch; load it with backend='torch'"
    )
