"""TCWMPlanningEnv: GoalEnv compliance, rewards, goals, imagination and dream mode."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from wall_checkpoint import build_wall_checkpoint

from tcwm_gym.data.dataset import OfflineDataset
from tcwm_gym.envs.planning_env import TCWMPlanningEnv
from tcwm_gym.tasks.wall import WallTask

ACTIONS = np.random.default_rng(0).uniform(-1, 1, (6, 2)).astype(np.float32)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    return build_wall_checkpoint(tmp_path_factory.mktemp("wall"))


@pytest.fixture(scope="module")
def ckpt(built):
    return built[0]


def _env(ckpt, **kw) -> TCWMPlanningEnv:
    return TCWMPlanningEnv("wall", ckpt, **kw)


def _pooled(env, frame, proprio):
    return env.wm.pooled(env.wm.encode(frame[None], np.asarray(proprio, np.float32)[None]))[0].numpy()


@pytest.mark.parametrize("kw", [{}, {"reward_type": "sparse"}, {"dream": True},
                                {"dream": True, "reward_type": "sparse"}])
def test_passes_gymnasium_and_sb3_checkers(ckpt, kw):
    env = _env(ckpt, **kw)
    try:
        from gymnasium_robotics.core import GoalEnv

        assert isinstance(env, GoalEnv)
    except ImportError:
        pass
    check_env(env)
    sb3_check_env(env)  # includes the GoalEnv checks: reward == compute_reward, vectorised


def test_observation_is_pooled_latent_of_frame_and_goal(ckpt):
    env = _env(ckpt)
    obs, info = env.reset(seed=0)
    assert set(obs) == {"observation", "achieved_goal", "desired_goal"}
    assert all(v.dtype == np.float32 and v.shape == (16,) for v in obs.values())
    frame, proprio = env.task.render(), env.task.proprio()
    np.testing.assert_allclose(obs["observation"], _pooled(env, frame, proprio), atol=1e-6)
    np.testing.assert_array_equal(obs["observation"], obs["achieved_goal"])
    np.testing.assert_allclose(obs["desired_goal"], env.goal_latent().mean(1)[0].numpy(), atol=1e-6)
    assert env.current_latent().shape == env.goal_latent().shape == (1, 4, 16)
    # The default goal is the protocol's: a state in the room opposite the start.
    assert WallTask.room(env.goal_state[:2]) != WallTask.room(env.task.get_state()[:2])
    assert info["is_success"] is False


def test_reset_is_deterministic_and_obs_are_fresh(ckpt):
    env = _env(ckpt)
    a, _ = env.reset(seed=3)
    a_steps = [env.step(x)[0]["achieved_goal"] for x in ACTIONS[:3]]
    b, _ = env.reset(seed=3)
    b_steps = [env.step(x)[0]["achieved_goal"] for x in ACTIONS[:3]]
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    np.testing.assert_array_equal(np.stack(a_steps), np.stack(b_steps))
    obs, _ = env.reset(seed=3)
    obs["desired_goal"][:] = 0
    np.testing.assert_array_equal(env.step(ACTIONS[0])[0]["desired_goal"], b["desired_goal"])


def test_compute_reward_is_vectorised_dense_and_sparse(ckpt):
    dense, sparse = _env(ckpt), _env(ckpt, reward_type="sparse", distance_threshold=1.0)
    rng = np.random.default_rng(0)
    ag, dg = rng.normal(size=(7, 16)).astype(np.float32), rng.normal(size=(7, 16)).astype(np.float32)
    dg[2] = ag[2] + 0.01
    r = dense.compute_reward(ag, dg, [{}] * 7)
    assert r.shape == (7,) and r.dtype == np.float32
    np.testing.assert_allclose(r, -np.linalg.norm(ag - dg, axis=-1), rtol=1e-6)
    np.testing.assert_allclose([dense.compute_reward(ag[i], dg[i], {}) for i in range(7)], r, rtol=1e-6)
    s = sparse.compute_reward(ag, dg, None)
    np.testing.assert_array_equal(s, -(np.linalg.norm(ag - dg, axis=-1) > 1.0).astype(np.float32))
    assert s[2] == 0.0 and set(np.unique(s)) <= {0.0, -1.0}
    assert dense.compute_reward(ag.reshape(7, 1, 16), dg[None], {}).shape == (7, 7)  # broadcasting batch dims
    with pytest.raises(ValueError, match="call reset"):
        _env(ckpt, reward_type="sparse").compute_reward(ag, dg, {})


def test_step_reward_and_info_follow_the_goal(ckpt):
    env = _env(ckpt, reward_type="sparse")
    obs, _ = env.reset(seed=1)
    assert env.distance_threshold > 0
    obs, reward, terminated, truncated, info = env.step(ACTIONS[0])
    assert reward == env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
    assert info["room"] in (0, 1) and "task_reward" in info  # the simulator's fields survive
    assert info["is_success"] == env.task.is_success(env.goal_state)


def test_goal_state_is_rendered_then_the_start_restored(ckpt):
    env = _env(ckpt)
    env.reset(seed=5)
    start = env.task.get_state()
    goal = np.array([50.0, 50.0, 0.0, 0.0])
    obs, info = env.reset(seed=5, options={"goal_state": goal})
    np.testing.assert_array_equal(env.task.get_state(), start)
    np.testing.assert_array_equal(env.goal_state, goal)
    probe = WallTask(image_size=16)
    probe.set_state(goal)
    np.testing.assert_allclose(obs["desired_goal"], _pooled(env, probe.render(), probe.proprio()), atol=1e-6)
    assert env.task.is_success() == env.task.is_success(goal)  # set_goal() was called
    # Simulator success: a goal at the current state is reached at once.
    _, info = env.reset(seed=5, options={"goal_state": start})
    assert info["is_success"] is True


def test_start_velocity_keeps_the_seeds_start_position(ckpt):
    env = _env(ckpt)
    env.reset(seed=5)
    start = env.task.get_state()
    obs, _ = env.reset(seed=5, options={"start_velocity": [1.5, -2.0], "goal_state": np.array([50.0, 50.0, 0, 0])})
    np.testing.assert_array_equal(env.task.get_state(), [start[0], start[1], 1.5, -2.0])
    # The observation is encoded from the moving start (its proprio carries the velocity).
    expected = _pooled(env, env.task.render(), env.task.proprio())
    np.testing.assert_allclose(obs["observation"], expected, atol=1e-6)
    with pytest.raises(ValueError, match=r"start_velocity must be \(vx, vy\)"):
        env.reset(seed=5, options={"start_velocity": [1.0, 2.0, 3.0]})


def test_goal_image_uses_the_latent_threshold(ckpt):
    env = _env(ckpt)
    env.reset(seed=2)
    frame, proprio = env.task.render(), env.task.proprio()
    obs, info = env.reset(seed=2, options={"goal_image": frame, "goal_proprio": proprio})
    assert env.goal_state is None and info["latent_distance"] < 1e-5 and info["is_success"] is True
    with pytest.raises(ValueError, match="needs a goal"):
        env.task.is_success()  # the previous goal state was cleared
    far = WallTask(image_size=16)
    far.set_state(np.array([55.0, 8.0, 0, 0]))
    obs, info = env.reset(seed=2, options={"goal_image": far.render()})  # mean proprio
    assert info["is_success"] is (info["latent_distance"] <= env.distance_threshold)
    np.testing.assert_allclose(obs["desired_goal"], _pooled(env, far.render(), env.wm.proprio_norm.mean), atol=1e-6)


def test_goal_from_dataset(built):
    ckpt, dataset = built
    env = _env(ckpt)
    obs, _ = env.reset(seed=0, options={"goal_from_dataset": (str(dataset), 1, 5)})
    with OfflineDataset(dataset) as ds:
        ep = ds.episode(1, keys=("rgb", "proprio", "states"))
    np.testing.assert_array_equal(env.goal_state, ep["states"][5])
    np.testing.assert_allclose(obs["desired_goal"], _pooled(env, ep["rgb"][5], ep["proprio"][5]), atol=1e-6)
    with pytest.raises(ValueError, match="out of range"):
        env.reset(seed=0, options={"goal_from_dataset": (str(dataset), 1, 99)})


def test_bad_options_are_refused(ckpt):
    env = _env(ckpt)
    with pytest.raises(ValueError, match="only one"):
        env.reset(options={"goal_state": np.zeros(4), "goal_image": np.zeros((16, 16, 3), np.uint8)})
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"goal": np.zeros(4)})
    with pytest.raises(ValueError, match="reward_type"):
        _env(ckpt, reward_type="shaped")
    with pytest.raises(ValueError, match=r"'wall'.*'pointmaze'"):
        TCWMPlanningEnv("pointmaze", ckpt)


def test_imagine_shapes_and_history(ckpt):
    env = _env(ckpt)
    env.reset(seed=0)
    fs, a = env.wm.frameskip, env.wm.action_dim
    acts = np.random.default_rng(1).uniform(-1, 1, (300, 5, fs * a)).astype(np.float32)
    fut = env.imagine(None, acts)
    assert fut.shape == (300, 5, 4, 16) and not fut.requires_grad
    explicit = env.imagine(env.current_latent()[:, None].expand(300, 1, 4, 16), torch.from_numpy(acts))
    torch.testing.assert_close(fut, explicit)
    z0 = env.current_latent()
    env.step(ACTIONS[0])
    env.step(ACTIONS[1])  # frameskip 2: the reset frame and this one form a 2-frame history
    z_hist, a_hist = env.history()
    assert z_hist.shape == (1, 2, 4, 16) and a_hist.shape == (1, 1, fs * a)
    torch.testing.assert_close(z_hist[:, 0], z0)
    torch.testing.assert_close(z_hist[:, 1], env.current_latent())
    np.testing.assert_allclose(a_hist[0, 0].numpy(), np.concatenate(ACTIONS[:2]))
    want = env.wm.rollout(z_hist.expand(300, -1, -1, -1), acts, a_hist=a_hist.expand(300, -1, -1))
    torch.testing.assert_close(env.imagine(None, acts), want)


def test_dream_steps_the_model_not_the_simulator(ckpt):
    env = _env(ckpt, dream=True, max_episode_steps=3)
    obs, _ = env.reset(seed=4)
    state = env.task.get_state()
    z0 = env.current_latent()
    fs = env.wm.frameskip
    obs, reward, terminated, truncated, info = env.step(ACTIONS[0])
    np.testing.assert_array_equal(env.task.get_state(), state)  # no simulator step
    want = env.wm.rollout(z0[:, None], np.tile(ACTIONS[0], fs)[None, None])[:, 0]
    torch.testing.assert_close(env.current_latent(), want)
    np.testing.assert_allclose(obs["observation"], want.mean(1)[0].numpy(), atol=1e-6)
    assert obs["observation"].shape == (16,) and obs["observation"].dtype == np.float32
    assert reward == env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
    assert info["is_success"] == (info["latent_distance"] <= env.distance_threshold)
    assert terminated is False and truncated is False
    # The second dream step conditions on both model frames (num_hist 2).
    z_hist, a_hist = env.history()
    assert z_hist.shape == (1, 2, 4, 16) and a_hist.shape == (1, 1, fs * env.wm.action_dim)
    flags = [env.step(a)[3] for a in ACTIONS[1:3]]
    assert flags == [False, True]
    np.testing.assert_array_equal(env.task.get_state(), state)


def test_render_and_step_before_reset(ckpt):
    import gymnasium as gym

    env = _env(ckpt, render_mode="rgb_array", dream=True)
    with pytest.raises(gym.error.ResetNeeded):
        env.step(ACTIONS[0])
    env.reset(seed=0)
    start = env.render()
    env.step(ACTIONS[0])
    # No visual decoder in this checkpoint: dream renders fall back to the (unchanged) simulator frame.
    assert env.wm.visual_decoder is None
    np.testing.assert_array_equal(env.render(), start)
    assert start.shape == (16, 16, 3) and start.dtype == np.uint8
    assert _env(ckpt).render() is None


def test_sampled_goals_already_reached_at_the_start_are_redrawn(ckpt, monkeypatch):
    env = _env(ckpt)
    env.reset(seed=3)
    real = WallTask.sample_goal
    drawn = []

    def sampler(self, rng):  # the first draw is the start state itself, which is "reached"
        goal = self.get_state() if not drawn else real(self, rng)
        drawn.append(goal)
        return goal

    monkeypatch.setattr(WallTask, "sample_goal", sampler)
    _, info = env.reset(seed=4)
    assert len(drawn) == 2 and not info["is_success"]
    np.testing.assert_array_equal(env.goal_state, drawn[1])
    monkeypatch.setattr(WallTask, "sample_goal", lambda self, rng: self.get_state())
    with pytest.raises(RuntimeError, match="reached at the start"):
        env.reset(seed=5)


@pytest.mark.parametrize("kind", ["noise", "jitter"])
def test_perturb_corrupts_observed_frames_only_and_is_seeded(ckpt, kind):
    clean, noisy = _env(ckpt), _env(ckpt, perturb=kind)
    a, _ = clean.reset(seed=5)
    b, _ = noisy.reset(seed=5)
    np.testing.assert_array_equal(a["desired_goal"], b["desired_goal"])  # the goal frame stays clean
    assert not np.allclose(a["observation"], b["observation"])
    np.testing.assert_array_equal(noisy.task.get_state(), clean.task.get_state())  # the simulator is untouched
    steps = [noisy.step(x)[0]["observation"] for x in ACTIONS[:2]]
    clean_steps = [clean.step(x)[0]["observation"] for x in ACTIONS[:2]]
    assert not np.allclose(steps, clean_steps)
    again, _ = noisy.reset(seed=5)  # the perturbation stream restarts from the episode seed
    np.testing.assert_array_equal(again["observation"], b["observation"])
    np.testing.assert_array_equal(np.stack([noisy.step(x)[0]["observation"] for x in ACTIONS[:2]]), np.stack(steps))
    other, _ = noisy.reset(seed=6)
    assert noisy.perturb.kind == kind and not np.allclose(other["observation"], b["observation"])
    with pytest.raises(ValueError, match="unknown perturbation"):
        _env(ckpt, perturb="blur")


def test_envs_step_the_simulator_as_the_models_data_did(tmp_path):
    """A model trained on PointMaze data collected at 5 substeps gets envs that step 5 times too."""
    from conftest import TINY_MODEL

    from tcwm_gym.data.collect import CollectConfig, collect
    from tcwm_gym.data.embed import embed_dataset
    from tcwm_gym.encoders import load_encoder
    from tcwm_gym.envs.factory import make_latent_env
    from tcwm_gym.world_model import load_world_model
    from tcwm_gym.world_model.train import TrainConfig, train

    torch.set_num_threads(1)
    data = collect(CollectConfig(task="pointmaze", episodes=3, max_steps=12, out=str(tmp_path / "m.h5"),
                                 image_size=16, substeps=5), progress=False)
    cache = embed_dataset(data, load_encoder("random", dim=24, grid=2, input_size=16, seed=0), progress=False)
    train(TrainConfig(dataset=str(data), cache=str(cache), out=str(tmp_path / "run"), steps=2, batch_size=4,
                      val_batches=1, vis_steps=0), {**TINY_MODEL, "proprio_emb_dim": 4}, progress=False)
    ckpt = tmp_path / "run" / "best.safetensors"
    wm = load_world_model(ckpt)
    assert wm.task_options == {"substeps": 5}
    env = TCWMPlanningEnv("pointmaze", wm)
    latent = make_latent_env("pointmaze", checkpoint=ckpt)
    try:
        assert env.task.substeps == 5 and latent.unwrapped.task.substeps == 5
        assert TCWMPlanningEnv("pointmaze", wm, substeps=1).task.substeps == 1  # an explicit option wins
    finally:
        env.close()
        latent.close()
