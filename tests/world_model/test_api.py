"""load_world_model: encode / predict / rollout / decode, and the checkpoint error paths."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tcwm_gym.encoders import load_encoder
from tcwm_gym.errors import CheckpointError
from tcwm_gym.world_model import load_world_model
from tcwm_gym.world_model.heads import VisualDecoder
from tcwm_gym.world_model.train import TrainConfig, train
from tcwm_gym.evaluation.visual import visual_loss

SMALL = dict(num_hist=2, frameskip=2, d_z=16, d_s=4, pred_depth=1, pred_heads=2, pred_mlp_dim=32,
             proprio_emb_dim=4, action_emb_dim=4)


@pytest.fixture
def trained(dot_dataset, tmp_path):
    ds, cache = dot_dataset
    cfg = TrainConfig(dataset=str(ds), cache=str(cache), out=str(tmp_path / "run"), steps=4,
                      batch_size=8, val_batches=1, vis_steps=20)
    train(cfg, SMALL, progress=False)
    return tmp_path / "run" / "best.safetensors", ds


def _enc():
    return load_encoder("random", dim=24, grid=2, input_size=16, seed=0)


def test_loaded_model_encodes_rolls_out_and_decodes(trained):
    ckpt, ds = trained
    wm = load_world_model(ckpt)  # rebuilds the random encoder from the recorded info
    assert wm.task == "wall" and wm.latent_dim == 16 and wm.num_tokens == 4 and wm.frameskip == 2
    assert not wm.model.training and not any(p.requires_grad for p in wm.model.parameters())
    frames = np.random.default_rng(0).integers(0, 255, (3, 16, 16, 3), dtype=np.uint8)
    z = wm.encode(frames, np.zeros((3, 4), np.float32))
    assert z.shape == (3, 4, 16)
    zb = load_world_model(ckpt, encoder=_enc()).encode(frames, np.zeros((3, 4)))
    torch.testing.assert_close(z, zb)
    acts = np.random.default_rng(1).uniform(-1, 1, (3, 5, 4)).astype(np.float32)
    fut, prop = wm.rollout(z[:, None], acts, return_proprio=True)
    assert fut.shape == (3, 5, 4, 16) and prop.shape == (3, 5, 4)
    torch.testing.assert_close(fut[:, 0], wm.predict(z[:, None], acts[:, :1]))
    assert wm.decode_embedding(z).shape == (3, 4, 24)
    img = wm.decode_image(fut[:, -1])
    assert img.shape == (3, 64, 64, 3) and img.dtype == np.uint8
    with pytest.raises(ValueError, match="frameskip\\*action_dim"):
        wm.rollout(z[:, None], acts[..., :3])
    with pytest.raises(ValueError, match="proprio must be"):
        wm.encode(frames, np.zeros((3, 5)))


def test_visual_decoder_sends_no_gradient_into_the_model(trained):
    ckpt, _ = trained
    wm = load_world_model(ckpt)
    model = wm.model.train()
    for p in model.parameters():
        p.requires_grad_(True)
    tokens = torch.randn(2, 1, 4, 24)
    z = model.encode(tokens, torch.zeros(2, 1, 4))
    dec = VisualDecoder(24, 4, image_size=16, channels=16)
    visual_loss(dec, model.decode_embedding(z), torch.rand(2, 1, 3, 16, 16)).backward()
    assert all(p.grad is None for p in model.parameters())
    assert all(p.grad is not None for p in dec.parameters())


def test_checkpoint_error_paths(trained, tmp_path):
    ckpt, _ = trained
    with pytest.raises(CheckpointError, match="does not exist"):
        load_world_model(tmp_path / "missing.safetensors")
    bad = tmp_path / "trunc.safetensors"
    bad.write_bytes(ckpt.read_bytes()[:200])
    with pytest.raises(CheckpointError, match="truncated") as err:
        load_world_model(bad)
    assert "\n" not in str(err.value)
    from safetensors.torch import save_file

    save_file({"w": torch.zeros(2)}, str(tmp_path / "foreign.safetensors"))
    with pytest.raises(CheckpointError, match="not a tcwm-gym checkpoint"):
        load_world_model(tmp_path / "foreign.safetensors")
    other = load_encoder("random", dim=32, grid=2, input_size=16, seed=0)
    with pytest.raises(CheckpointError, match="trained on random"):
        load_world_model(ckpt, encoder=other)


def test_checkpoint_file_gets_the_umask_mode_like_its_sidecar(trained):
    ckpt, _ = trained
    import os

    mask = os.umask(0)
    os.umask(mask)
    assert ckpt.stat().st_mode & 0o777 == 0o666 & ~mask
    assert ckpt.with_suffix(".json").stat().st_mode & 0o777 == 0o666 & ~mask
