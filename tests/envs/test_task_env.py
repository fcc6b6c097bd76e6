"""TaskEnv: Gymnasium/SB3 compliance, seeding, fresh arrays, truncation, info, rendering."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from tcwm_gym.envs.task_env import TaskEnv
from tcwm_gym.tasks import make_task


def _wall(**kw) -> TaskEnv:
    return TaskEnv("wall", image_size=16, **kw)


def test_passes_gymnasium_and_sb3_checkers():
    check_env(_wall(render_mode="rgb_array"), skip_render_check=False)
    with pytest.warns(UserWarning, match="36x36"):  # SB3's CnnPolicy remark on 16-px images
        sb3_check_env(_wall())


def test_spaces_and_dtypes():
    env = _wall()
    assert env.action_space == gym.spaces.Box(-1, 1, (2,), np.float32)
    assert env.observation_space["pixels"] == gym.spaces.Box(0, 255, (16, 16, 3), np.uint8)
    assert env.observation_space["proprio"].shape == (4,)
    assert env.observation_space["proprio"].dtype == np.float32
    obs, _ = env.reset(seed=0)
    assert obs["pixels"].dtype == np.uint8 and obs["proprio"].dtype == np.float32
    assert env.observation_space.contains(obs)
    obs, reward, terminated, truncated, info = env.step(np.zeros(2, np.float32))
    assert env.observation_space.contains(obs)
    assert isinstance(reward, float) and terminated is False and truncated is False


def test_reset_seed_matches_task_seed_and_is_deterministic():
    env, task = _wall(), make_task("wall", image_size=16)
    obs, _ = env.reset(seed=7)
    task.reset(seed=7)
    np.testing.assert_array_equal(obs["pixels"], task.render())
    np.testing.assert_array_equal(obs["proprio"], task.proprio())
    actions = np.random.default_rng(0).uniform(-1, 1, (5, 2)).astype(np.float32)
    runs = []
    for _ in range(2):
        o, _ = env.reset(seed=3)
        traj = [o["proprio"]] + [env.step(a)[0]["proprio"] for a in actions]
        runs.append(np.stack(traj))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(env.reset(seed=3)[0]["proprio"], env.reset(seed=4)[0]["proprio"])


def test_unseeded_resets_draw_from_np_random():
    a, b = _wall(), _wall()
    a.reset(seed=5)
    b.reset(seed=5)
    first = [a.reset()[0]["proprio"] for _ in range(3)]
    second = [b.reset()[0]["proprio"] for _ in range(3)]
    np.testing.assert_array_equal(np.stack(first), np.stack(second))
    assert not np.array_equal(first[0], first[1])


def test_fresh_arrays_every_call():
    env = _wall(render_mode="rgb_array")
    obs, _ = env.reset(seed=0)
    keep = {k: v.copy() for k, v in obs.items()}
    obs["pixels"][:] = 0
    obs["proprio"][:] = 123.0
    frame = env.render()
    frame[:] = 7
    again, _ = env.reset(seed=0)
    np.testing.assert_array_equal(again["pixels"], keep["pixels"])
    np.testing.assert_array_equal(again["proprio"], keep["proprio"])
    np.testing.assert_array_equal(env.render(), keep["pixels"])
    step_obs = env.step(np.zeros(2))[0]
    assert step_obs["pixels"] is not again["pixels"] and not np.shares_memory(step_obs["pixels"], again["pixels"])


def test_truncates_at_max_episode_steps():
    env = _wall()
    assert env.max_episode_steps == env.task.spec.max_steps == 50
    env = _wall(max_episode_steps=3)
    env.reset(seed=0)
    flags = [env.step(np.zeros(2))[3] for _ in range(3)]
    assert flags == [False, False, True]
    env.reset(seed=0)
    assert env.step(np.zeros(2))[3] is False  # the counter restarts at reset
    with pytest.raises(ValueError, match="max_episode_steps"):
        _wall(max_episode_steps=0)


def test_info_keeps_simulator_fields_and_success_only_where_intrinsic():
    env = _wall()
    _, info = env.reset(seed=0)
    assert "is_success" not in info  # wall has no intrinsic success test
    info = env.step(np.zeros(2))[4]
    assert info["room"] == env.task.room(env.task.get_state()[:2])
    pusht = TaskEnv("pusht", image_size=96)
    assert pusht.task.spec.intrinsic_success
    _, info = pusht.reset(seed=0)
    assert info["is_success"] is False
    info = pusht.step(np.zeros(2))[4]
    assert isinstance(info["is_success"], bool)
    pusht.close()


def test_render_modes_and_errors():
    assert _wall().render() is None
    env = _wall(render_mode="rgb_array")
    env.reset(seed=1)
    frame = env.render()
    assert frame.shape == (16, 16, 3) and frame.dtype == np.uint8
    with pytest.raises(ValueError, match="render_mode"):
        _wall(render_mode="human")
    with pytest.raises(gym.error.ResetNeeded):
        _wall().step(np.zeros(2))
    with pytest.raises(ValueError, match="unknown task"):
        TaskEnv("nope")


def test_accepts_a_built_task():
    task = make_task("wall", image_size=32)
    env = TaskEnv(task)
    assert env.task is task and env.observation_space["pixels"].shape == (32, 32, 3)
    with pytest.raises(ValueError, match="image_size"):
        TaskEnv(task, image_size=16)
