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
