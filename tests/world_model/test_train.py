"""Trainer: checkpoints, logs, resume bit-for-bit, held-out split, error paths."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import torch

from tcwm_gym.world_model.checkpoint import read_checkpoint
from tcwm_gym.world_model.train import TrainConfig, train

SMALL = dict(num_hist=2, frameskip=2, d_z=16, d_s=4, pred_depth=1, pred_heads=2, pred_mlp_dim=32,
             proprio_emb_dim=4, action_emb_dim=4)


def _cfg(ds, cache, out, **kw):
    base = dict(dataset=str(ds), cache=str(cache), out=str(out), epochs=3, steps_per_epoch=5, batch_size=8,
                val_batches=2, log_every=1, seed=0, vis_steps=0)
    base.update(kw)
    return TrainConfig(**base)


def test_train_writes_checkpoints_logs_and_learns(dot_dataset, tmp_path):
    ds, cache = dot_dataset
    res = train(_cfg(ds, cache, tmp_path / "run", epochs=4, steps_per_epoch=8, lr=3e-3), SMALL, progress=False)
    run = tmp_path / "run"
    for name in ("last.safetensors", "best.safetensors", "train_state.pt", "log.csv", "config.json", "last.json"):
        assert (run / name).exists(), name
    rows = list(csv.DictReader((run / "log.csv").open()))
    train_rows = [r for r in rows if r["split"] == "train"]
    val_rows = [r for r in rows if r["split"] == "val"]
    assert len(train_rows) == 32 and len(val_rows) == 4
    assert float(train_rows[-1]["total"]) < float(train_rows[0]["total"])
    state, head = read_checkpoint(run / "best.safetensors")
    assert head["task"] == "wall" and head["model"]["d_z"] == 16 and head["encoder"]["name"] == "random"
    # The held-out episodes recorded in the checkpoint are disjoint from the training ones.
    assert set(head["train"]["val_episodes"]).isdisjoint(head["train"]["train_episodes"])
    assert len(head["proprio_norm"]["mean"]) == 4 and res["step"] == 32


def test_resume_continues_bit_for_bit(dot_dataset, tmp_path):
    ds, cache = dot_dataset
    full = train(_cfg(ds, cache, tmp_path / "full"), SMALL, progress=False)
    # Interrupted after 1 epoch (max_minutes=0 stops after the first checkpoint), then resumed.
    part = train(_cfg(ds, cache, tmp_path / "part", max_minutes=0.0), SMALL, progress=False)
    assert part["epoch"] == 1
    resumed = train(_cfg(ds, cache, tmp_path / "part", resume=True), progress=False)
    assert resumed["epoch"] == 3 and resumed["step"] == full["step"]
    a, _ = read_checkpoint(tmp_path / "full" / "last.safetensors")
    b, _ = read_checkpoint(tmp_path / "part" / "last.safetensors")
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0, msg=k)
    assert resumed["val"] == pytest.approx(full["val"])


def test_ablation_and_baseline_methods_train(dot_dataset, tmp_path):
    ds, cache = dot_dataset
    for i, over in enumerate([dict(method="dinowm"), dict(use_align=False), dict(use_rec=False),
                              dict(projector="random"), dict(method="muzero")]):
        res = train(_cfg(ds, cache, tmp_path / f"r{i}", epochs=1), {**SMALL, **over}, progress=False)
        assert np.isfinite(res["val"]["total"]), over


def test_errors_are_one_line(dot_dataset, tmp_path):
    ds, cache = dot_dataset
    with pytest.raises(FileNotFoundError, match="nothing to resume"):
        train(_cfg(ds, cache, tmp_path / "none", resume=True), SMALL, progress=False)
    with pytest.raises(ValueError, match="no training window fits"):
        train(_cfg(ds, cache, tmp_path / "long"), {**SMALL, "num_hist": 6, "frameskip": 5}, progress=False)
