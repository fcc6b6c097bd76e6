"""The paper's encoder path end to end, on a tiny random DINOv2 saved like a real snapshot.

``tcwm embed --encoder dinov2-vits14 --encoder-path DIR`` -> ``tcwm train --profile paper``
(shrunk by explicit options) -> ``gym.make("TCWM-Wall-v0", encoder_path=DIR)`` and
``load_world_model(ckpt, encoder_path=DIR)``; and the one-line errors for a missing or
malformed weights folder.
"""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import write_dot_dataset

import tcwm_gym  # noqa: F401  (registers the ids)
from tcwm_gym.cli import main as tcwm
from tcwm_gym.errors import WeightsNotFoundError

transformers = pytest.importorskip("transformers")

HOWTO = "huggingface-cli download facebook/dinov2-small --local-dir DIR"
# The paper profile with every size shrunk so that two optimiser steps take well under a second.
SHRINK = ["--d-z", "16", "--d-s", "4", "--pred-depth", "1", "--pred-heads", "2", "--pred-mlp-dim", "32",
          "--proprio-emb-dim", "4", "--action-emb-dim", "4", "--num-hist", "2", "--frameskip", "2",
          "--batch-size", "4", "--val-batches", "1", "--vis-steps", "0", "--threads", "1", "--device", "cpu"]


def _save_tiny_dinov2(folder, layers: int = 1) -> None:
    """A ViT-S-width (384-d) random DINOv2 written as ``config.json`` + ``model.safetensors``."""
    torch.manual_seed(0)
    config = transformers.Dinov2Config(hidden_size=384, num_hidden_layers=layers, num_attention_heads=6,
                                       intermediate_size=64, image_size=56, patch_size=14)
    transformers.Dinov2Model(config).save_pretrained(folder)


@pytest.fixture(scope="module")
def dino_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("dinov2-small")
    _save_tiny_dinov2(folder)
    return folder


@pytest.fixture(scope="module")
def dots(tmp_path_factory):
    return write_dot_dataset(tmp_path_factory.mktemp("dots") / "dots.h5", episodes=5, length=12, size=16)


def _embed(dots, folder, capsys) -> tuple[int, str]:
    rc = tcwm(["embed", str(dots), "--encoder", "dinov2-vits14", "--encoder-path", str(folder), "--no-progress"])
    return rc, capsys.readouterr().err.strip()


@pytest.fixture(scope="module")
def dino_ckpt(dots, dino_dir, tmp_path_factory):
    """Tokens from the tiny DINOv2 via ``tcwm embed``, then a few paper-profile training steps."""
    assert tcwm(["embed", str(dots), "--encoder", "dinov2-vits14", "--encoder-path", str(dino_dir),
                 "--no-progress"]) == 0
    run = tmp_path_factory.mktemp("dino_run")
    assert tcwm(["train", str(dots), "--encoder", "dinov2-vits14", "--profile", "paper", "--out", str(run),
                 "--no-progress", "--steps", "2", *SHRINK]) == 0
    return run / "best.safetensors"


def test_embed_train_and_wrap_with_dinov2(dino_ckpt, dino_dir):
    from tcwm_gym.envs.task_env import TaskEnv
    from tcwm_gym.world_model.checkpoint import read_header

    header = read_header(dino_ckpt)
    assert header["encoder"]["name"] == "dinov2-vits14" and header["encoder"]["grid"] == [16, 16]
    assert header["encoder"]["weights"].startswith(f"{dino_dir.name}/model.safetensors (sha256 ")
    env = gym.make("TCWM-Wall-v0", checkpoint=dino_ckpt, encoder_path=dino_dir)
    wm = env.get_wrapper_attr("wm")
    assert wm.encoder.info.name == "dinov2-vits14" and wm.num_tokens == 256 and wm.latent_dim == 16
    assert wm.cfg.dropout == 0.1 and wm.cfg.tau == 0.01  # the paper profile, shrunk only where asked
    obs, _ = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape == (16,) and obs.dtype == np.float32
    obs, reward, *_ = env.step(env.action_space.sample())
    assert np.all(np.isfinite(obs)) and np.isfinite(reward)
    frame = TaskEnv("wall", image_size=16).reset(seed=0)[0]
    want = wm.pooled(wm.encode(frame["pixels"][None], frame["proprio"][None]))[0].numpy()
    np.testing.assert_allclose(env.reset(seed=0)[0], want, rtol=1e-5, atol=1e-6)


def test_load_world_model_takes_the_dinov2_folder(dino_ckpt, dino_dir):
    from tcwm_gym.world_model import load_world_model

    # path= is DINOv2's own weights keyword: it used to collide with the checkpoint parameter.
    for wm in (load_world_model(dino_ckpt, encoder_path=dino_dir), load_world_model(dino_ckpt, path=dino_dir)):
        assert wm.encoder.info.name == "dinov2-vits14" and wm.num_tokens == 256
        assert wm.encoder.info.weights.startswith(f"{dino_dir.name}/model.safetensors")
    with pytest.raises(ValueError, match="drop encoder_path="):
        load_world_model(dino_ckpt, encoder=wm.encoder, encoder_path=dino_dir)


def _malformed(root, kind: str):
    folder = root / kind
    if kind == "missing":
        return folder
    _save_tiny_dinov2(folder)
    if kind == "truncated-weights":
        data = (folder / "model.safetensors").read_bytes()
        (folder / "model.safetensors").write_bytes(data[:100])
    elif kind == "bad-config":
        (folder / "config.json").write_text("{ not json")
    elif kind == "not-dinov2":
        (folder / "config.json").write_text(json.dumps({"model_type": "bert", "hidden_size": 384}))
    elif kind == "weights-of-another-model":
        _save_tiny_dinov2(root / "two", layers=2)
        (folder / "config.json").write_text((root / "two" / "config.json").read_text())
    elif kind == "no-weights":
        (folder / "model.safetensors").unlink()
    return folder


@pytest.mark.parametrize("kind", ["missing", "no-weights", "truncated-weights", "bad-config", "not-dinov2",
                                  "weights-of-another-model"])
def test_missing_or_malformed_folder_is_one_line_naming_the_fix(dots, tmp_path, capsys, kind):
    folder = _malformed(tmp_path, kind)
    capsys.readouterr()  # drop transformers' save_pretrained progress bar
    rc, err = _embed(dots, folder, capsys)
    assert rc == 2
    assert err.startswith("tcwm embed: error: ") and "\n" not in err
    assert HOWTO in err and "--encoder-path DIR" in err


def test_wrapped_env_with_a_malformed_folder_says_how(dino_ckpt, tmp_path):
    with pytest.raises(WeightsNotFoundError, match="not DINOv2") as err:
        gym.make("TCWM-Wall-v0", checkpoint=dino_ckpt, encoder_path=_malformed(tmp_path, "not-dinov2"))
    assert HOWTO in str(err.value) and "\n" not in str(err.value)
