"""DINOv2 loader: never downloads, explains how to get the weights, wraps HF models."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
import torch

from tcwm_gym.encoders import dinov2
from tcwm_gym.encoders.dinov2 import Dinov2Encoder, describe_dinov2, load_dinov2


def test_empty_folder_raises_howto(tmp_path):
    with pytest.raises(FileNotFoundError) as err:
        load_dinov2(path=tmp_path)
    msg = str(err.value)
    assert "\n" not in msg
    assert "huggingface-cli download facebook/dinov2-small --local-dir DIR" in msg
    assert "--encoder-path DIR" in msg
    if importlib.util.find_spec("transformers") is None:
        assert "pip install transformers" in msg


def test_missing_folder_raises_howto(tmp_path):
    with pytest.raises(FileNotFoundError, match="huggingface-cli download"):
        load_dinov2(path=tmp_path / "does-not-exist")


def test_empty_caches_raise_howto(tmp_path):
    # Both caches point at empty folders: nothing may be found, nothing downloaded.
    with pytest.raises(FileNotFoundError, match="pip install transformers"):
        load_dinov2(hf_cache_dir=tmp_path / "hf", hub_dir=tmp_path / "torchhub")


def test_hub_clone_without_checkpoint_refuses_to_download(tmp_path):
    repo = tmp_path / "torchhub" / "facebookresearch_dinov2_main"
    repo.mkdir(parents=True)
    (repo / "hubconf.py").write_text("raise RuntimeError('must not be imported')\n")
    with pytest.raises(FileNotFoundError, match="dinov2-small"):
        load_dinov2(hf_cache_dir=tmp_path / "hf", hub_dir=tmp_path / "torchhub")


def test_explicit_hub_clone_without_checkpoint_refuses_to_download(tmp_path):
    (tmp_path / "hubconf.py").write_text("raise RuntimeError('must not be imported')\n")
    with pytest.raises(FileNotFoundError, match="would download"):
        load_dinov2(path=tmp_path, hub_dir=tmp_path / "torchhub")


def test_hf_folder_without_transformers_says_how(tmp_path, monkeypatch):
    (tmp_path / "config.json").write_text("{}")
    (tmp_path / "model.safetensors").write_bytes(b"")
    monkeypatch.setattr(dinov2, "_has_transformers", lambda: False)
    with pytest.raises(ImportError, match="pip install transformers"):
        load_dinov2(path=tmp_path)


def test_bad_arguments():
    with pytest.raises(ValueError, match="multiple of 14"):
        load_dinov2(input_size=100)
    with pytest.raises(ValueError, match="dinov2-vits14"):
        load_dinov2(name="dinov3")


def test_describe_without_weights():
    info = describe_dinov2()
    assert (info.grid, info.dim, info.num_tokens) == ((16, 16), 384, 256)
    assert describe_dinov2(input_size=112).num_tokens == 64
    assert "ImageNet mean/std" in info.preprocessing


def _tiny_hf_model(hidden: int = 32, heads: int = 2):
    transformers = pytest.importorskip("transformers")
    torch.manual_seed(0)
    config = transformers.Dinov2Config(
        hidden_size=hidden, num_hidden_layers=1, num_attention_heads=heads, intermediate_size=64,
        image_size=56, patch_size=14,
    )
    return transformers.Dinov2Model(config).eval()


def test_tiny_random_hf_model_tokens():
    model = _tiny_hf_model()
    enc = Dinov2Encoder.from_hf_model(model, input_size=56, weights="random-init (test)")
    frames = np.random.default_rng(0).integers(0, 256, (2, 80, 80, 3), dtype=np.uint8)
    with torch.enable_grad():
        out = enc.encode(frames)
    assert out.shape == (2, 16, 32) and out.grad_fn is None
    assert not any(p.requires_grad for p in enc.parameters())
    # Patch tokens are last_hidden_state without the CLS token, after our preprocessing.
    x = enc.prepare(frames)
    with torch.no_grad():
        expected = model(pixel_values=x.contiguous()).last_hidden_state[:, 1:]
    torch.testing.assert_close(out, expected)
    assert torch.equal(enc.encode(frames), out)


def test_local_hf_folder_loads_offline(tmp_path):
    # A ViT-S-width (384-d), one-layer random model saved like a real snapshot.
    model = _tiny_hf_model(hidden=384, heads=6)
    model.save_pretrained(tmp_path)
    assert (tmp_path / "config.json").is_file() and (tmp_path / "model.safetensors").is_file()
    enc = load_dinov2(path=tmp_path, input_size=56)
    assert enc.info.grid == (4, 4) and enc.info.dim == 384
    assert enc.info.weights.startswith(f"{tmp_path.name}/model.safetensors (sha256 ")
    frames = np.random.default_rng(1).integers(0, 256, (2, 56, 56, 3), dtype=np.uint8)
    with torch.no_grad():
        expected = model(pixel_values=enc.prepare(frames).contiguous()).last_hidden_state[:, 1:]
    torch.testing.assert_close(enc.encode(frames), expected)


def test_local_folder_with_wrong_width_is_rejected(tmp_path):
    _tiny_hf_model().save_pretrained(tmp_path)
    with pytest.raises(ValueError, match="384"):
        load_dinov2(path=tmp_path, input_size=56)
