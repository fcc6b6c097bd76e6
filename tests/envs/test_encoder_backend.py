"""``encoder_backend=`` everywhere an env runs the encoder: same latents on both backends."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import tcwm_gym  # noqa: F401  (registers the ids)
from tcwm_gym.encoders.onnx_backend import CACHE_DIR_ENV
from tcwm_gym.envs.factory import make_latent_vec_env, make_planning_env
from tcwm_gym.envs.latent_wrapper import TCWMObservationWrapper, TCWMVectorObservationWrapper
from tcwm_gym.envs.model_source import resolve_world_model
from tcwm_gym.envs.task_env import TaskEnv

pytest.importorskip("onnxruntime")
ACTIONS = np.random.default_rng(1).uniform(-1, 1, (4, 2)).astype(np.float32)


@pytest.fixture(autouse=True)
def onnx_cache(tmp_path, monkeypatch):
    monkeypatch.setenv(CACHE_DIR_ENV, str(tmp_path / "cache"))


def _rollout(env) -> np.ndarray:
    obs = [env.reset(seed=3)[0]]
    obs += [env.step(a)[0] for a in ACTIONS]
    return np.stack(obs)


def test_gym_make_with_either_backend_gives_the_same_latents(wall_checkpoint):
    ckpt, _ = wall_checkpoint
    slow = gym.make("TCWM-Wall-v0", checkpoint=ckpt, history=2)
    fast = gym.make("TCWM-Wall-v0", checkpoint=ckpt, history=2, encoder_backend="onnxruntime")
    assert fast.unwrapped is not slow.unwrapped
    assert fast.get_wrapper_attr("wm").encoder.backend == "onnxruntime"
    assert slow.get_wrapper_attr("wm").encoder.backend == "torch"
    np.testing.assert_allclose(_rollout(fast), _rollout(slow), atol=1e-4)
    check_env(TCWMObservationWrapper(TaskEnv("wall", image_size=16), ckpt, encoder_backend="onnxruntime"))


def test_vector_envs_accept_the_backend(wall_checkpoint):
    ckpt, _ = wall_checkpoint
    kw = dict(checkpoint=ckpt, max_episode_steps=3)
    ref = make_latent_vec_env("wall", 2, **kw)
    by_entry = gym.make_vec("TCWM-Wall-v0", num_envs=2, encoder_backend="onnxruntime", **kw)
    assert isinstance(by_entry, TCWMVectorObservationWrapper)
    assert by_entry.wm.encoder.backend == "onnxruntime"
    a = np.stack([ACTIONS, ACTIONS[::-1]], axis=1)
    for env in (ref, by_entry):
        env.reset(seed=[0, 1])
    for step in a:
        np.testing.assert_allclose(by_entry.step(step)[0], ref.step(step)[0], atol=1e-4)


def test_loaded_models_are_converted_and_cached_per_backend(wall_checkpoint):
    ckpt, _ = wall_checkpoint
    torch_wm = resolve_world_model(ckpt, "wall")
    fast_wm = resolve_world_model(ckpt, "wall", encoder_backend="onnxruntime")
    assert fast_wm is resolve_world_model(ckpt, "wall", encoder_backend="onnxruntime")
    assert torch_wm is resolve_world_model(ckpt, "wall", encoder_backend="torch")
    assert fast_wm is not torch_wm and fast_wm.encoder.backend == "onnxruntime"
    converted = resolve_world_model(torch_wm, "wall", encoder_backend="onnxruntime")
    assert converted.encoder.backend == "onnxruntime" and converted.model is torch_wm.model
    assert resolve_world_model(converted, "wall") is converted  # None keeps a given model's encoder
    with pytest.raises(ValueError, match="choose one of: torch, onnxruntime"):
        resolve_world_model(ckpt, "wall", encoder_backend="tvm")


def test_planning_env_accepts_the_backend(wall_checkpoint):
    ckpt, _ = wall_checkpoint
    env = make_planning_env("wall", checkpoint=ckpt, encoder_backend="onnxruntime")
    assert env.wm.encoder.backend == "onnxruntime"
    obs, _ = env.reset(seed=0)
    assert obs["observation"].dtype == np.float32


def test_load_world_model_takes_the_backend(wall_checkpoint):
    from tcwm_gym.world_model.api import load_world_model

    wm = load_world_model(wall_checkpoint[0], backend="onnxruntime")
    assert wm.encoder.backend == "onnxruntime"
