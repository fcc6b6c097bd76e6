"""Registered ids: cheap registration, gym.make with checkpoints, defaults and refusals."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from wall_checkpoint import build_wall_checkpoint

import tcwm_gym  # noqa: F401  (registers the ids)
from tcwm_gym.envs.factory import task_from_id
from tcwm_gym.envs.latent_wrapper import TCWMObservationWrapper
from tcwm_gym.envs.model_source import CHECKPOINT_DIR_ENV, default_checkpoint
from tcwm_gym.envs.planning_env import TCWMPlanningEnv
from tcwm_gym.envs.registration import ENV_NAMES, goal_id, latent_id, task_id
from tcwm_gym.envs.task_env import TaskEnv
from tcwm_gym.tasks import task_names, task_spec

LATENT_IDS = [latent_id(t) for t in ENV_NAMES]


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    return build_wall_checkpoint(tmp_path_factory.mktemp("wall"))[0]


def _find(env: gym.Env, cls: type) -> gym.Env | None:
    while True:
        if isinstance(env, cls):
            return env
        if not hasattr(env, "env"):
            return None
        env = env.env


def test_all_ids_are_registered_with_string_entry_points():
    assert list(ENV_NAMES) == task_names()
    names = ["PointMaze", "Wall", "PushT", "Reacher", "Cheetah", "Hopper", "Lift", "Can", "Square"]
    for task, name in zip(ENV_NAMES, names):
        for env_id in (f"TCWM-{name}-v0", f"TCWM-{name}-Goal-v0", f"TCWMTask-{name}-v0"):
            spec = gym.spec(env_id)
            assert isinstance(spec.entry_point, str) and spec.kwargs == {"task": task}
            assert json.loads(spec.to_json())["id"] == env_id
            assert task_from_id(env_id) == task
    assert task_from_id("wall") == "wall" and task_from_id("tcwm_gym:TCWM-PushT-v0") == "pusht"


def test_import_registers_without_torch():
    code = ("import sys, gymnasium as gym, tcwm_gym; "
            "assert 'TCWM-Cheetah-v0' in gym.registry, 'not registered'; "
            "assert 'torch' not in sys.modules, 'torch imported'")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_make_latent_env_with_checkpoint(ckpt):
    env = gym.make("TCWM-Wall-v0", checkpoint=str(ckpt))
    wrapper = _find(env, TCWMObservationWrapper)
    assert wrapper is not None and isinstance(env.unwrapped, TaskEnv)
    assert env.unwrapped.task.spec.image_size == 16  # the checkpoint's recorded image size
    obs, _ = env.reset(seed=0)
    assert obs.shape == (16,) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    assert json.loads(env.spec.to_json())["kwargs"]["checkpoint"] == str(ckpt)
    flat = gym.make("TCWM-Wall-v0", checkpoint=ckpt, latent="flat", history=2, image_size=32)
    assert flat.observation_space.shape == (2 * 4 * 16,)
    assert flat.unwrapped.task.spec.image_size == 32
    assert _find(flat, TCWMObservationWrapper).wm is wrapper.wm  # one model per checkpoint


def test_make_goal_env_with_checkpoint(ckpt):
    env = gym.make("TCWM-Wall-Goal-v0", checkpoint=ckpt, reward_type="sparse")
    assert isinstance(env.unwrapped, TCWMPlanningEnv) and env.unwrapped.reward_type == "sparse"
    obs, info = env.reset(seed=0)
    assert obs["desired_goal"].shape == (16,) and "is_success" in info


def test_checkpoint_of_another_task_is_refused(ckpt):
    for env_id in ("TCWM-PointMaze-v0", "TCWM-PointMaze-Goal-v0"):
        with pytest.raises(ValueError, match=r"trained for task 'wall', not 'pointmaze'"):
            gym.make(env_id, checkpoint=ckpt)


def test_default_checkpoint_missing_and_found(ckpt, tmp_path, monkeypatch):
    monkeypatch.setenv(CHECKPOINT_DIR_ENV, str(tmp_path))
    assert default_checkpoint("Wall") == tmp_path / "wall.safetensors"
    with pytest.raises(FileNotFoundError) as err:
        gym.make("TCWM-Wall-v0")
    msg = str(err.value)
    assert "\n" not in msg and "tcwm build-default wall" in msg and str(tmp_path / "wall.safetensors") in msg
    shutil.copy(ckpt, tmp_path / "wall.safetensors")
    env = gym.make("TCWM-Wall-v0")
    assert env.reset(seed=0)[0].shape == (16,)
    monkeypatch.delenv(CHECKPOINT_DIR_ENV)
    assert default_checkpoint("wall").parts[-3:] == ("assets", "checkpoints", "wall.safetensors")


@pytest.mark.parametrize("task", list(ENV_NAMES))
def test_raw_task_ids_build(task):
    env = gym.make(task_id(task), image_size=32)  # construction only: simulators start at reset
    spec = task_spec(task)
    assert isinstance(env.unwrapped, TaskEnv)
    assert env.observation_space["pixels"].shape == (32, 32, 3)
    assert env.observation_space["proprio"].shape == (spec.proprio_dim,)
    assert env.action_space.shape == (spec.action_dim,)
    env.close()


@pytest.mark.slow
@pytest.mark.parametrize("task", list(ENV_NAMES))
def test_raw_task_ids_reset_and_step(task):
    env = gym.make(task_id(task), image_size=64)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    for _ in range(3):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs) and isinstance(reward, float)
    env.close()


@pytest.mark.parametrize("env_id", LATENT_IDS)
def test_registered_ids_pass_check_env(env_id):
    task = task_from_id(env_id)
    if not default_checkpoint(task).exists():
        pytest.skip("no shipped checkpoint")
    env = gym.make(env_id)
    check_env(env)
    sb3_check_env(env)
    env.close()
    # The goal env builds on the same checkpoint (its reset samples a goal: robosuite's is a
    # scripted rollout, so it is left to the planning benchmarks).
    goal = gym.make(goal_id(task))
    assert goal.observation_space["desired_goal"].shape == env.observation_space.shape
    goal.close()


@pytest.mark.slow
@pytest.mark.parametrize("env_id", [goal_id(t) for t in ENV_NAMES])
def test_registered_goal_ids_pass_check_env(env_id):
    task = task_from_id(env_id)
    if not default_checkpoint(task).exists():
        pytest.skip("no shipped checkpoint")
    env = gym.make(env_id)
    check_env(env.unwrapped)
    sb3_check_env(env.unwrapped)
    env.close()
