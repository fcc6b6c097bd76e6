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


# --- resumable runs (checkpoints under OUT/ckpt) ---


class _Crash(Exception):
    pass


def _resume_cfg(tmp_path, name="run", **kw):
    base = dict(total_steps=300, checkpoint_every=100, eval_every=100, learning_starts=50, batch_size=8,
                max_episode_steps=20, out=str(tmp_path / name))
    base.update(kw)
    return _cfg(tmp_path, None, "state", **base)


def _crash_after_checkpoint(monkeypatch, step):
    """Make the run raise right after its checkpoint at ``step`` is saved (a kill at that point)."""
    import agents.sac as sac

    real = sac.save_checkpoint

    def save_then_crash(model, ckpt, state):
        real(model, ckpt, state)
        if state["num_timesteps"] == step:
            raise _Crash

    monkeypatch.setattr(sac, "save_checkpoint", save_then_crash)


def test_killed_run_resumes_from_its_last_checkpoint(tmp_path, monkeypatch):
    from stable_baselines3 import SAC

    whole = train_sac(_resume_cfg(tmp_path, "whole"))
    with monkeypatch.context() as m:
        _crash_after_checkpoint(m, 200)
        with pytest.raises(_Crash):
            train_sac(_resume_cfg(tmp_path))
    run = tmp_path / "run"
    assert json.loads((run / "ckpt" / "state.json").read_text())["num_timesteps"] == 200
    assert (run / "evaluations.csv").read_text().splitlines()[1:][-1].startswith("200,")  # the curve so far survived
    assert not (run / "model.zip").exists()
    res = train_sac(_resume_cfg(tmp_path))
    steps = [c["step"] for c in res["curve"]]
    assert res["resumed_from"] == 200 and res["num_timesteps"] == 300
    assert steps == [c["step"] for c in whole["curve"]] == [100, 200, 300]
    assert all(a < b for a, b in zip(steps, steps[1:]))
    assert SAC.load(run / "model.zip").num_timesteps == 300
    assert not (run / "ckpt").exists()  # deleted once finished
    assert res["wall_s"] >= res["curve"][0]["wall_s"] > 0


def test_finished_run_returns_its_curve_without_training(tmp_path, monkeypatch):
    from stable_baselines3 import SAC

    first = train_sac(_resume_cfg(tmp_path, total_steps=100, checkpoint_every=50, eval_every=50))
    monkeypatch.setattr(SAC, "learn", lambda *a, **k: pytest.fail("a finished run trained again"))
    again = train_sac(_resume_cfg(tmp_path, total_steps=100, checkpoint_every=50, eval_every=50))
    assert [c["step"] for c in again["curve"]] == [50, 100]
    assert again["final_return"] == pytest.approx(first["final_return"])


def test_corrupt_checkpoint_is_one_line_naming_the_fix(tmp_path, monkeypatch, capsys):
    from tcwm_gym.errors import CheckpointError

    cfg = _resume_cfg(tmp_path, total_steps=200)
    with monkeypatch.context() as m:
        _crash_after_checkpoint(m, 100)
        with pytest.raises(_Crash):
            train_sac(cfg)
    ckpt = tmp_path / "run" / "ckpt"
    (ckpt / "state.json").write_text('{"num_timesteps": 1')  # truncated
    with pytest.raises(CheckpointError, match=f"delete {ckpt} to restart"):
        train_sac(cfg)
    (ckpt / "state.json").write_text('{"num_timesteps": 100, "curve": []}')
    (ckpt / "replay_buffer.pkl").write_bytes(b"\x80\x05trunc")
    assert main(["--task", "wall", "--obs", "state", "--total-steps", "200", "--checkpoint-every", "100",
                 "--eval-every", "100", "--learning-starts", "50", "--batch-size", "8", "--eval-episodes", "1",
                 "--max-episode-steps", "20", "--pixel-size", "36", "--buffer-size", "1000",
                 "--out", str(tmp_path / "run"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.endswith(f"delete {ckpt} to restart the run") and "unreadable" in err


def test_resuming_with_another_config_is_refused(tmp_path, monkeypatch):
    from tcwm_gym.errors import CheckpointError

    with monkeypatch.context() as m:
        _crash_after_checkpoint(m, 100)
        with pytest.raises(_Crash):
            train_sac(_resume_cfg(tmp_path, total_steps=200))
    with pytest.raises(CheckpointError, match=r"holds another run \(seed=0 \(now 1\), batch_size=8 \(now 16\)\)"):
        train_sac(_resume_cfg(tmp_path, total_steps=200, seed=1, batch_size=16))
    res = train_sac(_resume_cfg(tmp_path, total_steps=200, seed=1, resume=False))  # --no-resume starts over
    assert res["resumed_from"] == 0 and res["num_timesteps"] == 200


def test_pixel_frame_stack_is_channel_first_for_cnn_policy(tmp_path):
    from stable_baselines3 import SAC
    from stable_baselines3.common.env_checker import check_env

    cfg = _cfg(tmp_path, None, "pixels", frame_stack=3)
    env = make_env(cfg)
    assert env.observation_space.shape == (9, 36, 36) and env.observation_space.dtype == np.uint8
    first, _ = env.reset(seed=0)
    nxt, *_ = env.step(env.action_space.sample())
    assert nxt.shape == (9, 36, 36) and np.array_equal(nxt[3:6], first[6:9])  # frames shift by one slot
    check_env(env)
    model = SAC("CnnPolicy", env, buffer_size=50, batch_size=4, learning_starts=5)
    assert model.observation_space.shape == (9, 36, 36)  # taken as is: no VecTransposeImage
    model.learn(10)
    assert model.predict(first, deterministic=True)[0].shape == env.action_space.shape
    with pytest.raises(ValueError, match="frame_stack"):
        make_env(_cfg(tmp_path, None, "state", frame_stack=3))
