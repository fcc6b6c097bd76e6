"""Trainer: step budget, LR schedule, checkpoints and header, logs, resume bit-for-bit, z^s sparsity, errors."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import torch

from tcwm_gym.world_model.checkpoint import read_checkpoint
from tcwm_gym.world_model.train import TrainConfig, train

SMALL = dict(num_hist=2, frameskip=2, d_z=16, d_s=4, pred_depth=1, pred_heads=2, pred_mlp_dim=32,
             proprio_emb_dim=4, action_emb_dim=4)


def _cfg(ds, cache, out, **kw):
    base = dict(dataset=str(ds), cache=str(cache), out=str(out), steps=15, val_every=5, batch_size=8,
                val_batches=2, log_every=1, seed=0, vis_steps=0)
    base.update(kw)
    return TrainConfig(**base)


def test_train_writes_checkpoints_logs_and_learns(dot_dataset, tmp_path):
    ds, cache = dot_dataset
    res = train(_cfg(ds, cache, tmp_path / "run", steps=32, val_every=8, lr=3e-3), SMALL, progress=False)
    run = tmp_path / "run"
    for name in ("last.safetensors", "best.safetensors", "train_state.pt", "log.csv", "config.json", "last.json"):
        assert (run / name).exists(), name
    rows = list(csv.DictReader((run / "log.csv").open()))
    train_rows = [r for r in rows if r["split"] == "train"]
    val_rows = [r for r in rows if r["split"] == "val"]
    assert len(train_rows) == 32 and [int(r["step"]) for r in val_rows] == [8, 16, 24, 32]
    assert float(train_rows[-1]["total"]) < float(train_rows[0]["total"])
    assert all(np.isfinite(float(r["nmse_h1"])) for r in val_rows)
    # proprio R² from the predicted latent (probe fitted on encoded training latents) per validation
    r2 = [float(r["r2_h1"]) for r in val_rows]
    assert all(np.isfinite(v) and v <= 1.0 for v in r2) and all(r["r2_h1"] == "" for r in train_rows)
    state, head = read_checkpoint(run / "best.safetensors")
    assert head["task"] == "wall" and head["model"]["d_z"] == 16 and head["encoder"]["name"] == "random"
    # The held-out episodes recorded in the checkpoint are disjoint from the training ones.
    assert set(head["train"]["val_episodes"]).isdisjoint(head["train"]["train_episodes"])
    assert len(head["proprio_norm"]["mean"]) == 4 and res["step"] == 32


def test_step_budget_is_reached_over_several_passes(dot_dataset, tmp_path):
    ds, cache = dot_dataset
    res = train(_cfg(ds, cache, tmp_path / "run", steps=60, val_every=30, batch_size=32), SMALL, progress=False)
    _, head = read_checkpoint(tmp_path / "run" / "last.safetensors")
    tr = head["train"]
    assert res["step"] == 60 and tr["step"] == 60 and res["passes"] > 1 and not tr["schedule_cut"]
    size = tr["dataset_size"]
    assert size["episodes"] == size["train_episodes"] + size["val_episodes"] and size["train_windows"] > 0
    assert size["frames"] == size["train_frames"] + size["val_frames"]
    for key in ("commit", "date", "load1", "torch_threads", "minutes", "machine"):
        assert key in tr, key


def test_lr_schedule_spans_exactly_the_budget(dot_dataset, tmp_path):
    from tcwm_gym.world_model.config import get_profile
    from tcwm_gym.world_model.train import Trainer

    ds, cache = dot_dataset
    t = Trainer(_cfg(ds, cache, tmp_path / "run", steps=200, warmup=0.1, lr=1e-3), get_profile("cpu", **SMALL))
    lrs = [t.lr_at(s) for s in range(200)]
    assert lrs[19] == pytest.approx(1e-3) and lrs[0] == pytest.approx(1e-3 / 20)
    assert max(lrs) == pytest.approx(1e-3) and lrs[-1] < 1e-3 * 1e-3 and t.lr_at(200) == pytest.approx(0.0)


def test_resume_continues_bit_for_bit(dot_dataset, tmp_path):
    ds, cache = dot_dataset
    full = train(_cfg(ds, cache, tmp_path / "full"), SMALL, progress=False)
    # Interrupted at the first checkpoint (max_minutes=0), then resumed to the same budget.
    part = train(_cfg(ds, cache, tmp_path / "part", max_minutes=0.0), SMALL, progress=False)
    assert part["step"] == 5 and part["schedule_cut"]
    _, head = read_checkpoint(tmp_path / "part" / "last.safetensors")
    assert head["train"]["schedule_cut"] and head["train"]["step"] == 5
    resumed = train(_cfg(ds, cache, tmp_path / "part", resume=True), progress=False)
    assert resumed["step"] == full["step"] == 15
    a, _ = read_checkpoint(tmp_path / "full" / "last.safetensors")
    b, _ = read_checkpoint(tmp_path / "part" / "last.safetensors")
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0, msg=k)
    assert resumed["val"] == pytest.approx(full["val"])


def test_resuming_a_finished_run_with_a_visual_decoder(dot_dataset, tmp_path):
    ds, cache = dot_dataset
    first = train(_cfg(ds, cache, tmp_path / "run", steps=5, vis_steps=3), SMALL, progress=False)
    again = train(_cfg(ds, cache, tmp_path / "run", steps=5, vis_steps=3, resume=True), progress=False)
    assert first["step"] == again["step"] == 5
    _, head = read_checkpoint(tmp_path / "run" / "best.safetensors")
    assert head["visual_decoder"]["steps"] == 3


def test_group_sparsity_zeroes_whole_columns(dot_dataset, tmp_path):
    """The L2,1 proximal step sets whole columns of W_g exactly to 0; elementwise L1 does not."""
    from tcwm_gym.world_model.api import load_world_model

    ds, cache = dot_dataset
    zeros = {}
    for select, l1_g in (("group", 60.0), ("l1", 1e-4)):
        out = tmp_path / select
        train(_cfg(ds, cache, out, steps=60, val_every=60, lr=3e-3), {**SMALL, "zs_select": select, "l1_g": l1_g},
              progress=False)
        wm = load_world_model(out / "last.safetensors", load_encoder=False)
        rel = wm.model.task_relevance()
        zeros[select] = int((rel == 0).sum())
        assert 0 < len(wm.task_dims) <= 4 and bool((rel[wm.task_dims] > 0).all())
    assert zeros["group"] >= 3 and zeros["l1"] == 0


def test_ablation_and_baseline_methods_train(dot_dataset, tmp_path):
    ds, cache = dot_dataset
    for i, over in enumerate([dict(method="dinowm"), dict(use_align=False), dict(use_rec=False),
                              dict(projector="random"), dict(method="muzero")]):
        res = train(_cfg(ds, cache, tmp_path / f"r{i}", steps=5), {**SMALL, **over}, progress=False)
        assert np.isfinite(res["val"]["total"]), over


def test_errors_are_one_line(dot_dataset, tmp_path):
    ds, cache = dot_dataset
    with pytest.raises(FileNotFoundError, match="nothing to resume"):
        train(_cfg(ds, cache, tmp_path / "none", resume=True), SMALL, progress=False)
    with pytest.raises(ValueError, match="no training window fits"):
        train(_cfg(ds, cache, tmp_path / "long"), {**SMALL, "num_hist": 6, "frameskip": 5}, progress=False)


def test_a_resumed_run_appends_under_its_logs_own_header(dot_dataset, tmp_path):
    ds, cache = dot_dataset
    train(_cfg(ds, cache, tmp_path / "run", max_minutes=0.0), SMALL, progress=False)
    log = tmp_path / "run" / "log.csv"
    rows = list(csv.DictReader(log.open()))
    old = [c for c in rows[0] if c != "r2_h1"]  # a log written before r2_h1 was a column
    with log.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=old, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    train(_cfg(ds, cache, tmp_path / "run", resume=True), progress=False)
    lines = list(csv.reader(log.open()))
    assert lines[0] == old and all(len(line) == len(old) for line in lines)
    steps = [int(r["step"]) for r in csv.DictReader(log.open()) if r["split"] == "val"]
    assert steps == [5, 10, 15]
