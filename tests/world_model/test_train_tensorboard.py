"""``tcwm train --tensorboard DIR``: every loss term and validation metric as a scalar; a clear error without it."""

from __future__ import annotations

import csv
import sys

import pytest
from conftest import TINY_MODEL

from tcwm_gym.cli import main as tcwm
from tcwm_gym.world_model.train import TrainConfig, train


def _cfg(dataset, tmp_path, **kw) -> TrainConfig:
    ds, cache = dataset
    return TrainConfig(dataset=str(ds), cache=str(cache), out=str(tmp_path / "run"), steps=6, val_every=3,
                       batch_size=8, val_batches=1, log_every=2, vis_steps=0, **kw)


def _scalars(folder) -> dict[str, list]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(folder)).Reload()
    return {tag: [(e.step, e.value) for e in acc.Scalars(tag)] for tag in acc.Tags()["scalars"]}


def test_training_writes_loss_terms_and_validation_metrics(dot_dataset, tmp_path):
    pytest.importorskip("tensorboard")
    tb = tmp_path / "tb"
    train(_cfg(dot_dataset, tmp_path, tensorboard=str(tb)), TINY_MODEL, progress=False)
    scalars = _scalars(tb)
    rows = list(csv.DictReader((tmp_path / "run" / "log.csv").open()))  # log.csv is still written
    train_terms = {k for k, v in rows[0].items() if v} - {"split", "step", "passes", "minutes"}
    val_row = next(r for r in rows if r["split"] == "val")
    val_terms = {k for k, v in val_row.items() if v} - {"split", "step", "passes", "minutes"}
    assert {"total", "z_dyn", "lr"} <= train_terms and "nmse_h1" in val_terms
    assert {f"train/{k}" for k in train_terms} | {f"val/{k}" for k in val_terms} == set(scalars)
    assert [s for s, _ in scalars["train/total"]] == [2, 4, 6] and [s for s, _ in scalars["val/nmse_h1"]] == [3, 6]
    assert scalars["val/nmse_h1"][0][1] == pytest.approx(float(val_row["nmse_h1"]), rel=1e-5)


def test_resumed_log_drops_what_the_interrupted_segment_wrote_past_the_resume_step(tmp_path):
    pytest.importorskip("tensorboard")
    from tcwm_gym.world_model.tensorboard import ScalarLog

    first = ScalarLog(tmp_path)
    for step in range(1, 6):  # checkpointed at step 3, interrupted after step 5
        first.add({"split": "train", "step": step, "passes": 0.1, "total": float(step), "flag": True})
    first.close()
    resumed = ScalarLog(tmp_path, start_step=3)
    resumed.add({"split": "train", "step": 4, "total": 40.0, "nmse_h1": float("nan")})
    resumed.close()
    assert _scalars(tmp_path) == {"train/total": [(1, 1.0), (2, 2.0), (3, 3.0), (4, 40.0)]}
    ScalarLog(None).add({"split": "train", "step": 1, "total": 1.0})  # no folder: writes nothing


def test_missing_tensorboard_is_one_line_before_training(dot_dataset, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "tensorboard", None)  # what an uninstalled package looks like to import
    ds, cache = dot_dataset
    rc = tcwm(["train", str(ds), "--cache", str(cache), "--out", str(tmp_path / "run"), "--steps", "2",
               "--tensorboard", str(tmp_path / "tb"), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert err == ("tcwm train: error: --tensorboard needs the tensorboard package: "
                   "run `pip install 'tcwm-gym[tensorboard]'`")
    assert not (tmp_path / "run").exists() and not (tmp_path / "tb").exists()  # refused before anything ran
