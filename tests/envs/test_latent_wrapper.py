"""TCWMObservationWrapper / TCWMVectorObservationWrapper on the tiny wall checkpoint."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from wall_checkpoint import build_wall_checkpoint

from tcwm_gym.envs.factory import make_latent_vec_env
from tcwm_gym.envs.latent_wrapper import TCWMObservationWrapper, TCWMVectorObservationWrapper
from tcwm_gym.envs.model_source import resolve_world_model
from tcwm_gym.envs.task_env import TaskEnv
from tcwm_gym.world_model.api import TCWMWorldModel

ACTIONS = np.random.default_rng(0).uniform(-1, 1, (6, 2)).astype(np.float32)


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    return build_wall_checkpoint(tmp_path_factory.mktemp("wall"))[0]


@pytest.fixture(scope="module")
def wm(ckpt):
    return resolve_world_model(ckpt, "wall")


def _wrap(ckpt, latent="pooled", history=1, **env_kw):
    return TCWMObservationWrapper(TaskEnv("wall", image_size=16, **env_kw), ckpt, latent=latent, history=history)


def _with_task_dims(wm, dims):
    return TCWMWorldModel(wm.model, {**wm.header, "task_dims": list(dims)}, wm.encoder)


@pytest.mark.parametrize("history", [1, 3])
@pytest.mark.parametrize("latent", ["pooled", "flat", "task"])
def test_passes_gymnasium_and_sb3_checkers(ckpt, latent, history):
    env = _wrap(ckpt, latent, history)
    check_env(env)
    sb3_check_env(env)


def test_shapes_and_values_match_the_world_model(ckpt, wm):
    raw = TaskEnv("wall", image_size=16)
    obs_raw, _ = raw.reset(seed=2)
    z = wm.encode(obs_raw["pixels"][None], obs_raw["proprio"][None])  # (1, 4, 16)
    pooled = wm.pooled(z)[0].numpy()
    for latent, want in (("pooled", pooled), ("flat", z.reshape(-1).numpy()), ("task", pooled[wm.task_dims])):
        env = _wrap(ckpt, latent)
        obs, _ = env.reset(seed=2)
        assert env.observation_space == gym.spaces.Box(-np.inf, np.inf, want.shape, np.float32)
        assert obs.dtype == np.float32 and obs.shape == want.shape
        np.testing.assert_allclose(obs, want, rtol=1e-6, atol=1e-6)
    assert _wrap(ckpt, "flat").observation_space.shape == (4 * 16,)


def test_task_latent_selects_the_zs_block(ckpt, wm):
    model = _with_task_dims(wm, [0, 3, 5])
    pooled_env = TCWMObservationWrapper(TaskEnv("wall", image_size=16), model, latent="pooled")
    task_env = TCWMObservationWrapper(TaskEnv("wall", image_size=16), model, latent="task", history=2)
    assert task_env.observation_space.shape == (6,)
    p, _ = pooled_env.reset(seed=0)
    t, _ = task_env.reset(seed=0)
    np.testing.assert_array_equal(t, np.tile(p[[0, 3, 5]], 2))
    with pytest.raises(ValueError, match="task_dims"):
        TCWMObservationWrapper(TaskEnv("wall", image_size=16), _with_task_dims(wm, []), latent="task")


def test_history_stacks_and_refills_at_reset(ckpt):
    single, stacked = _wrap(ckpt, history=1), _wrap(ckpt, history=3)
    s0, _ = single.reset(seed=4)
    h0, _ = stacked.reset(seed=4)
    np.testing.assert_array_equal(h0, np.tile(s0, 3))  # filled with the first latent
    s1 = single.step(ACTIONS[0])[0]
    h1 = stacked.step(ACTIONS[0])[0]
    np.testing.assert_array_equal(h1, np.concatenate([s0, s0, s1]))
    s2 = single.step(ACTIONS[1])[0]
    h2 = stacked.step(ACTIONS[1])[0]
    np.testing.assert_array_equal(h2, np.concatenate([s0, s1, s2]))
    r, _ = stacked.reset(seed=9)
    np.testing.assert_array_equal(r.reshape(3, -1), np.repeat(r[None, :16], 3, 0))


def test_deterministic_fresh_float32_and_info_passthrough(ckpt):
    env = _wrap(ckpt, history=2)
    runs = []
    for _ in range(2):
        o, _ = env.reset(seed=11)
        steps = [env.step(a) for a in ACTIONS[:3]]
        runs.append(np.stack([o] + [s[0] for s in steps]))
        assert all(s[4]["room"] in (0, 1) for s in steps)  # the simulator's info survives
    np.testing.assert_array_equal(runs[0], runs[1])
    o, _ = env.reset(seed=11)
    keep = o.copy()
    o[:] = 1e6  # mutating a returned observation must not leak into the next one
    nxt = env.step(np.zeros(2))[0]
    assert nxt.dtype == np.float32 and np.all(np.abs(nxt) < 1e5)
    np.testing.assert_array_equal(nxt[:16], keep[16:])


def test_encodes_without_gradients(ckpt):
    env = _wrap(ckpt)
    with torch.enable_grad():
        env.reset(seed=0)
        env.step(np.zeros(2))
    assert not any(p.requires_grad or p.grad is not None for p in env.wm.model.parameters())


def test_refuses_bad_envs_options_and_other_tasks(ckpt):
    with pytest.raises(ValueError, match="history"):
        _wrap(ckpt, history=0)
    with pytest.raises(ValueError, match="latent must be one of"):
        _wrap(ckpt, latent="mean")
    with pytest.raises(ValueError, match="'pixels' and 'proprio'"):
        TCWMObservationWrapper(gym.make("Pendulum-v1"), ckpt)
    with pytest.raises(ValueError, match=r"'wall'.*'pointmaze'"):
        TCWMObservationWrapper(TaskEnv("pointmaze", image_size=16), ckpt)


def test_shares_one_model_per_checkpoint(ckpt):
    assert _wrap(ckpt).wm is _wrap(ckpt, latent="flat").wm


def test_vector_wrapper_equals_single_wrappers_with_autoreset(ckpt, wm):
    venv = make_latent_vec_env("TCWM-Wall-v0", 2, checkpoint=ckpt, history=2, max_episode_steps=3)
    singles = [_wrap(ckpt, history=2, max_episode_steps=3) for _ in range(2)]
    assert venv.single_observation_space.shape == (32,) and venv.observation_space.shape == (2, 32)
    calls = []
    original = venv.wm.encode

    def counting_encode(frames, proprio):
        calls.append(len(frames))
        return original(frames, proprio)

    venv.wm.encode = counting_encode  # instance attribute: counts calls, still the real encoder
    try:
        vobs, _ = venv.reset(seed=5)
        venv_calls = list(calls)
        sobs = [env.reset(seed=5 + i)[0] for i, env in enumerate(singles)]
        np.testing.assert_allclose(vobs, np.stack(sobs), atol=1e-6)
        done = [False, False]
        for t in range(6):
            acts = np.stack([ACTIONS[t], -ACTIONS[t]])
            del calls[:]
            vobs, vrew, vterm, vtrunc, _ = venv.step(acts)
            venv_calls += calls
            for i, env in enumerate(singles):
                if done[i]:  # NEXT_STEP autoreset: this step returns the reset observation
                    sobs[i], _ = env.reset()
                    done[i] = False
                else:
                    sobs[i], _, term, trunc, _ = env.step(acts[i])
                    done[i] = term or trunc
            np.testing.assert_allclose(vobs, np.stack(sobs), atol=1e-6)
            assert vobs.dtype == np.float32
        assert venv_calls == [2] * 7  # one batched encoder call per reset/step
    finally:
        del venv.wm.encode
    venv.close()


def test_vector_wrapper_partial_reset_with_autoreset_disabled(ckpt):
    from gymnasium.vector import AutoresetMode, SyncVectorEnv

    venv = SyncVectorEnv([lambda: TaskEnv("wall", image_size=16)] * 2, autoreset_mode=AutoresetMode.DISABLED)
    wrapped = TCWMVectorObservationWrapper(venv, ckpt, history=2, task="wall")
    o0, _ = wrapped.reset(seed=1)
    o1 = wrapped.step(np.zeros((2, 2), np.float32))[0]
    o2, _ = wrapped.reset(options={"reset_mask": np.array([True, False])})
    np.testing.assert_array_equal(o2[1], o1[1])  # the other sub-env's history is untouched
    np.testing.assert_array_equal(o2[0, :16], o2[0, 16:])  # the reset one is refilled
    with pytest.raises(ValueError, match=r"'wall'.*'pointmaze'"):
        TCWMVectorObservationWrapper(venv, ckpt, task="pointmaze")


@pytest.mark.slow
def test_async_forkserver_vector_env_matches_sync(ckpt):
    kw = dict(checkpoint=ckpt, latent="flat", history=2)
    sync = make_latent_vec_env("wall", 2, vectorization_mode="sync", **kw)
    asyn = make_latent_vec_env("wall", 2, vectorization_mode="async", **kw)
    try:
        np.testing.assert_allclose(asyn.reset(seed=0)[0], sync.reset(seed=0)[0], atol=1e-6)
        for t in range(3):
            acts = np.stack([ACTIONS[t], ACTIONS[t + 1]])
            np.testing.assert_allclose(asyn.step(acts)[0], sync.step(acts)[0], atol=1e-6)
    finally:
        asyn.close()
        sync.close()


def test_make_vec_on_registered_id_gives_the_batched_wrapper(ckpt):
    import gymnasium as gym

    venv = gym.make_vec("TCWM-Wall-v0", num_envs=2, checkpoint=ckpt, history=2, max_episode_steps=3)
    try:
        assert isinstance(venv, TCWMVectorObservationWrapper) and venv.num_envs == 2
        ref = make_latent_vec_env("wall", 2, checkpoint=ckpt, history=2, max_episode_steps=3)
        np.testing.assert_allclose(venv.reset(seed=3)[0], ref.reset(seed=3)[0], atol=1e-6)
        acts = np.stack([ACTIONS[0], ACTIONS[1]])
        np.testing.assert_allclose(venv.step(acts)[0], ref.step(acts)[0], atol=1e-6)
        assert venv.spec is not None and venv.spec.id == "TCWM-Wall-v0"
        ref.close()
    finally:
        venv.close()


@pytest.mark.parametrize("task", ["wall", "pointmaze", "reacher"])
def test_rebuilt_shipped_checkpoints_select_a_strict_zs_block(task):
    """The rebuilt default checkpoints' z^s is a strict block, so latent="task" differs from "pooled"."""
    from tcwm_gym.envs.model_source import default_checkpoint
    from tcwm_gym.world_model.checkpoint import read_header

    head = read_header(default_checkpoint(task))
    dims, d_z, d_s = head["task_dims"], head["model"]["d_z"], head["model"]["d_s"]
    assert 0 < len(dims) <= d_s < d_z
    env_id = {"wall": "TCWM-Wall-v0", "pointmaze": "TCWM-PointMaze-v0", "reacher": "TCWM-Reacher-v0"}[task]
    if task != "wall":
        return  # the simulators of the other two are exercised by the slow registration tests
    task_env = gym.make(env_id, latent="task")
    pooled_env = gym.make(env_id, latent="pooled")
    try:
        zs, _ = task_env.reset(seed=0)
        z, _ = pooled_env.reset(seed=0)
        assert zs.shape == (len(dims),) and z.shape == (d_z,)
        np.testing.assert_allclose(zs, z[dims], rtol=1e-5, atol=1e-6)
    finally:
        task_env.close()
        pooled_env.close()
