"""A real 2-process CPU (gloo) data-parallel training run under torchrun."""

from __future__ import annotations

import csv
import os
import subprocess
import sys

from tcwm_gym.world_model.checkpoint import read_checkpoint


def test_torchrun_two_process_gloo(dot_dataset, tmp_path):
    ds, cache = dot_dataset
    out = tmp_path / "ddp"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           "-m", "tcwm_gym.cli", "train", str(ds), "--cache", str(cache), "--out", str(out),
           "--steps", "6", "--val-every", "3", "--batch-size", "8", "--val-batches", "1",
           "--vis-steps", "0", "--num-hist", "2", "--frameskip", "2", "--d-z", "16", "--d-s", "4",
           "--pred-depth", "1", "--pred-heads", "2", "--pred-mlp-dim", "32", "--no-progress"]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=240)
    assert res.returncode == 0, res.stderr[-2000:]
    # Both ranks took the same synchronised steps (each on its half of the batches);
    # rank 0 wrote the checkpoint and log.csv, rank 1 only its own log.
    steps = []
    for name in ("log.csv", "log.rank1.csv"):
        rows = list(csv.DictReader((out / name).open()))
        steps.append([int(r["step"]) for r in rows if r["split"] == "val"])
    assert steps[0] == steps[1] == [3, 6]
    _, head = read_checkpoint(out / "last.safetensors")
    assert head["train"]["step"] == 6 and not (out / "last.rank1.safetensors").exists()
