"""agents.sac: SB3 SAC trains on the latent env and on each baseline observation."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.sac import SACConfig, main, make_env, train_sac


def _cfg(tmp_path, ckpt, obs, **kw):
    base = dict(task="wall", obs=obs, checkpoint=str(ckpt), total_steps=60, learning_starts=20, batch_size=16,
                eval_every=30, eval_episodes=1, max_episode_steps=15, out=str(tmp_path / obs), progress=False,
                pixel_size=36, buffer_size=1000)
    base.update(kw)
    return SACConfig(**base)


def test_sac_on_latents_trains_saves_and_reloads(tmp_path, wall_checkpoint):
    from stable_baselines3 import SAC

    ckpt, _ = wall_checkpoint
    res = train_sac(_cfg(tmp_path, ckpt, "latent"))
    assert [c["step"] for c in res["curve"]] == [30, 60]
    assert all(np.isfinite(c["return_mean"]) for c in res["curve"])
    model = SAC.load(tmp_path / "latent" / "model.zip")
    env = make_env(_cfg(tmp_path, ckpt, "latent"))
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == env.observation_space.shape == (16,)
    a, _ = model.predict(obs, deterministic=True)
    assert a.shape == (2,) and np.all(np.abs(a) <= 1)
    assert (tmp_path / "latent" / "evaluations.csv").read_text().startswith("step,return_mean")


@pytest.mark.parametrize("obs", ["state", "pixels"])
def test_sac_on_baseline_observations(tmp_path, wall_checkpoint, obs):
    res = train_sac(_cfg(tmp_path, wall_checkpoint[0], obs, total_steps=30, eval_every=30))
    assert res["obs"] == obs and np.isfinite(res["final_return"])


def test_cli(tmp_path, wall_checkpoint, capsys):
    assert main(["--task", "wall", "--obs", "state", "--total-steps", "25", "--learning-starts", "10",
                 "--batch-size", "8", "--eval-every", "25", "--eval-episodes", "1", "--max-episode-steps", "10",
                 "--out", str(tmp_path / "cli"), "--no-progress"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["obs"] == "state"


def test_tensorboard_logs_losses_and_evaluations(tmp_path, wall_checkpoint):
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    tb = tmp_path / "tb"
    train_sac(_cfg(tmp_path, wall_checkpoint[0], "state", total_steps=40, eval_every=20, tensorboard=str(tb)))
    runs = [p for p in tb.iterdir() if p.is_dir()]
    assert [p.name for p in runs] == ["sac-wall-state-s0_1"]
    tags = EventAccumulator(str(runs[0])).Reload().Tags()["scalars"]
    assert {"eval/return_mean", "eval/return_std", "train/critic_loss", "train/actor_loss"} <= set(tags)


def test_tensorboard_missing_is_one_clear_line(tmp_path, monkeypatch, capsys):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "tensorboard" else real(name, *a))
    assert main(["--task", "wall", "--obs", "state", "--tensorboard", str(tmp_path / "tb"),
                 "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == ("agents.sac: error: --tensorboard needs the tensorboard package: "
                   "run `pip install 'tcwm-gym[tensorboard]'`")
    assert not (tmp_path / "out").exists()  # refused before anything was built


def test_embedding_observation_on_onnxruntime(tmp_path, wall_checkpoint, monkeypatch):
    pytest.importorskip("onnxruntime")
    monkeypatch.setenv("TCWM_CACHE_DIR", str(tmp_path / "cache"))
    env = make_env(_cfg(tmp_path, wall_checkpoint[0], "embedding", encoder_backend="onnxruntime"))
    assert env.encoder.backend == "onnxruntime"
    obs, _ = env.reset(seed=0)
    assert obs.shape == (320,) and obs.dtype == np.float32
