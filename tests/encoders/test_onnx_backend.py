"""The onnxruntime encoder backend: same tokens as torch, cached graph, clear errors."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest
import torch

from tcwm_gym.cli import main as tcwm
from tcwm_gym.encoders import load_encoder, load_encoder_from_info
from tcwm_gym.encoders import onnx_backend
from tcwm_gym.encoders.onnx_backend import (
    CACHE_DIR_ENV,
    OnnxRuntimeConfig,
    OnnxRuntimeEncoder,
    cache_dir,
    graph_path,
    to_onnxruntime,
    with_backend,
)

pytest.importorskip("onnxruntime")
pytest.importorskip("onnx")
skimage_data = pytest.importorskip("skimage.data")


@pytest.fixture(autouse=True)
def onnx_cache(tmp_path, monkeypatch):
    monkeypatch.setenv(CACHE_DIR_ENV, str(tmp_path / "cache"))
    return tmp_path / "cache" / "onnx"


@pytest.fixture(scope="module")
def lite0():
    return load_encoder("efficientnet-lite0")


@pytest.fixture(scope="module")
def real_frames():
    """Photographs of different sizes plus a rendered Wall frame, all uint8 RGB."""
    from tcwm_gym.envs.task_env import TaskEnv

    env = TaskEnv("wall", image_size=128)
    wall = env.reset(seed=0)[0]["pixels"]
    env.close()
    photos = (skimage_data.chelsea(), skimage_data.coffee(), skimage_data.astronaut())
    return np.stack([p[:300, :300] for p in photos]), wall


def test_backends_give_the_same_tokens_on_real_frames(lite0, real_frames):
    photos, wall = real_frames
    fast = load_encoder("efficientnet-lite0", backend="onnxruntime")
    assert isinstance(fast, OnnxRuntimeEncoder) and fast.backend == "onnxruntime" and lite0.backend == "torch"
    assert fast.info == lite0.info  # caches and checkpoints do not depend on the backend
    for frames in (photos, photos[:1], wall):
        a, b = lite0.encode(frames), fast.encode(frames)
        assert a.shape == b.shape and b.dtype == torch.float32
        assert float((a - b).abs().max()) < 1e-4
    np.testing.assert_allclose(fast.encode_batched(photos, batch_size=2), lite0.encode_batched(photos), atol=1e-4)


def test_frozen_encoder_contract(real_frames):
    fast = load_encoder("random", dim=24, grid=2, input_size=32, backend="onnxruntime")
    with torch.enable_grad():
        out = fast.encode(real_frames[0])
    assert out.grad_fn is None and not out.is_inference()
    assert fast.encode(np.zeros((0, 32, 32, 3), np.uint8)).shape == (0, 4, 24)
    with pytest.raises(ValueError, match="uint8"):
        fast.encode(np.zeros((1, 32, 32, 3), np.float32))
    assert "backend=onnxruntime" in repr(fast)


def test_graph_is_cached_atomically_and_reused(onnx_cache, monkeypatch):
    first = load_encoder("random", dim=8, grid=2, input_size=32, seed=1, backend="onnxruntime")
    assert first.graph_file.parent == onnx_cache
    assert [p.name for p in onnx_cache.iterdir()] == [first.graph_file.name]  # no temporary left behind

    def no_export(*args, **kwargs):
        raise AssertionError("the cached graph should have been reused")

    monkeypatch.setattr(onnx_backend, "export_onnx", no_export)
    again = load_encoder("random", dim=8, grid=2, input_size=32, seed=1, backend="onnxruntime")
    assert again.graph_file == first.graph_file
    monkeypatch.undo()
    monkeypatch.setenv(CACHE_DIR_ENV, str(onnx_cache.parent))
    other = load_encoder("random", dim=8, grid=2, input_size=32, seed=2, backend="onnxruntime")
    assert other.graph_file != first.graph_file  # other weights, other graph


def test_corrupt_cached_graph_is_exported_again(real_frames, caplog):
    torch_enc = load_encoder("random", dim=8, grid=2, input_size=32)
    path = graph_path(torch_enc)
    path.parent.mkdir(parents=True)
    path.write_bytes(b"not an onnx file")
    fast = to_onnxruntime(torch_enc)
    assert "exporting it again" in caplog.text
    assert float((fast.encode(real_frames[1]) - torch_enc.encode(real_frames[1])).abs().max()) < 1e-5


def test_cache_location_follows_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv(CACHE_DIR_ENV, str(tmp_path / "own"))
    assert cache_dir() == tmp_path / "own"
    monkeypatch.delenv(CACHE_DIR_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "xdg" / "tcwm_gym"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache_dir() == tmp_path / "home" / ".cache" / "tcwm_gym"
    enc = load_encoder("random", dim=8, grid=2, input_size=32)
    assert graph_path(enc, OnnxRuntimeConfig(cache_dir=str(tmp_path / "x"))).parent == tmp_path / "x"


def test_backend_errors_are_one_line(monkeypatch):
    with pytest.raises(ValueError, match="torch, onnxruntime"):
        load_encoder("random", backend="tensorrt")
    fast = load_encoder("random", dim=8, grid=2, input_size=32, backend="onnxruntime")
    assert with_backend(fast, "onnxruntime") is fast and with_backend(fast, None) is fast
    with pytest.raises(ValueError, match="backend='torch'"):
        with_backend(fast, "torch")
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "onnxruntime" else real(name, *a))
    with pytest.raises(ImportError) as err:
        load_encoder("random", dim=8, grid=2, input_size=32, backend="onnxruntime")
    assert "pip install 'tcwm-gym[onnx]'" in str(err.value) and "\n" not in str(err.value)


def test_rebuild_from_info_on_either_backend(lite0):
    fast = load_encoder_from_info(lite0.info.to_dict(), backend="onnxruntime")
    assert fast.backend == "onnxruntime" and fast.info == lite0.info


def test_dinov2_exports_too(tmp_path, real_frames):
    transformers = pytest.importorskip("transformers")
    torch.manual_seed(0)
    config = transformers.Dinov2Config(hidden_size=384, num_hidden_layers=1, num_attention_heads=6,
                                       intermediate_size=64, image_size=56, patch_size=14)
    transformers.Dinov2Model(config).save_pretrained(tmp_path / "dino")
    ref = load_encoder("dinov2-vits14", path=tmp_path / "dino", input_size=56)
    fast = load_encoder("dinov2-vits14", path=tmp_path / "dino", input_size=56, backend="onnxruntime")
    assert float((ref.encode(real_frames[0]) - fast.encode(real_frames[0])).abs().max()) < 1e-4


def test_embed_cli_backend(tmp_path, capsys):
    from conftest import write_dot_dataset

    from tcwm_gym.data.embed import EmbeddingCache

    ds = write_dot_dataset(tmp_path / "dots.h5", episodes=2, length=5, size=16)
    caches = {}
    for backend in ("torch", "onnxruntime"):
        out = tmp_path / f"{backend}.emb.h5"
        assert tcwm(["embed", str(ds), "--encoder", "random", "--backend", backend, "--out", str(out),
                     "--no-progress"]) == 0
        caches[backend] = out
        assert json.loads(capsys.readouterr().out)["encoder"]["name"] == "random"
    with EmbeddingCache(caches["torch"]) as a, EmbeddingCache(caches["onnxruntime"]) as b:
        assert a.encoder_info == b.encoder_info
        np.testing.assert_allclose(a.tokens("demo_0"), b.tokens("demo_0"), atol=2e-3)  # float16 storage
    assert tcwm(["embed", str(ds), "--encoder", "random", "--encoder-path", "x.pth", "--no-progress"]) == 2
    assert "has no weights" in capsys.readouterr().err


def test_runs_offline_without_telemetry(tmp_path):
    # ONNX Runtime queues usage telemetry under ~/.cache/Microsoft for upload unless told
    # not to; the backend must leave nothing there (and so never try to send it).
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k not in ("ORT_DISABLE_TELEMETRY", "XDG_CACHE_HOME", CACHE_DIR_ENV)}
    env["HOME"] = str(tmp_path)
    code = ("import numpy as np; from tcwm_gym.encoders import load_encoder; "
            "e = load_encoder('random', dim=8, grid=2, input_size=32, backend='onnxruntime'); "
            "print(tuple(e.encode(np.zeros((1, 32, 32, 3), np.uint8)).shape))")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "(1, 4, 8)"
    assert sorted(p.name for p in (tmp_path / ".cache").iterdir()) == ["tcwm_gym"]
