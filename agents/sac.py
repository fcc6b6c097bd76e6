"""Stable-Baselines3 SAC on TC-WM latents (or on a baseline observation), with evaluation.

Usage::

    python -m agents.sac --task reacher --obs latent --total-steps 20000 --out runs/sac-reacher
    python -m agents.sac --task cheetah --obs pixels          # SB3 CnnPolicy on 64 px frames
    python -m agents.sac --task reacher --encoder-backend onnxruntime --tensorboard runs/tb

``--obs`` picks what the agent sees, all on the same simulator and reward:
``latent`` (the TC-WM latent of ``gym.make("TCWM-<Task>-v0")``), ``embedding`` (pooled
frozen-encoder tokens, no world model), ``pixels`` (raw frames, ``CnnPolicy``) and
``state`` (the true proprio/state vector); ``--frame-stack K`` stacks the last K pixel frames
channel-first (``(3K, S, S)``). ``--tensorboard DIR`` passes SB3's
``tensorboard_log`` (losses, episode returns and the periodic evaluation returns);
it needs the optional ``tensorboard`` package (``pip install 'tcwm-gym[tensorboard]'``).

Runs are resumable: every ``--checkpoint-every`` env steps the model, the replay buffer and
the curve so far are saved under ``OUT/ckpt/``, and a re-run with the same ``--out`` continues
from there (``--no-resume`` starts over; a finished run returns its stored curve).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import logging
import os
import shutil
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from agents.sac_run import check_same_run, finished_curve, load_checkpoint, save_checkpoint, write_curve
from tcwm_gym.atomic import atomic_path, write_text_atomic
from tcwm_gym.errors import TCWMError

__all__ = ["SACConfig", "make_env", "train_sac", "evaluate_policy_returns", "tensorboard_dir", "stack_frames",
           "RESUME_FIELDS"]

TENSORBOARD_HINT = "pip install 'tcwm-gym[tensorboard]'"

log = logging.getLogger(__name__)

RESUME_FIELDS = ("task", "obs", "seed", "total_steps", "batch_size", "learning_rate", "gradient_steps", "latent",
                 "history", "pixel_size", "frame_stack")
"""Config fields a resumed (or reused finished) run must share with the run folder's ``config.json``."""


@dataclass(frozen=True)
class SACConfig:
    """Options of ``python -m agents.sac``."""

    task: str = "reacher"
    """Task id (`tcwm tasks`)."""
    obs: Literal["latent", "embedding", "pixels", "state"] = "latent"
    """What the agent observes."""
    checkpoint: str | None = None
    """World-model checkpoint for --obs latent (default: the task's shipped one)."""
    latent: Literal["pooled", "flat", "task"] = "pooled"
    """Which latent the wrapper emits."""
    history: int = 1
    """Latents stacked per observation."""
    total_steps: int = 20_000
    """Environment steps of training."""
    max_episode_steps: int | None = None
    """Episode length (default: the task's own)."""
    learning_starts: int = 1_000
    """Random-action steps before learning."""
    batch_size: int = 256
    """SAC batch size."""
    buffer_size: int = 100_000
    """Replay capacity (transitions)."""
    learning_rate: float = 3e-4
    """Adam learning rate of actor and critics."""
    gradient_steps: int = 1
    """Gradient steps per environment step."""
    pixel_size: int = 64
    """Frame size for --obs pixels."""
    frame_stack: int = 1
    """Last frames stacked channel-first for --obs pixels (1: the frame alone)."""
    eval_every: int = 2_000
    """Evaluate every this many environment steps."""
    eval_episodes: int = 3
    """Episodes per evaluation (deterministic policy)."""
    seed: int = 0
    """Seed of the env and the agent."""
    out: str = "runs/sac"
    """Output folder: model.zip, evaluations.csv, config.json; ckpt/ while the run is unfinished."""
    progress: bool = True
    """Show SB3's progress bar."""
    threads: int = 1
    """torch CPU threads."""
    encoder_backend: Literal["torch", "onnxruntime"] = "torch"
    """Runtime of the frozen encoder for --obs latent/embedding (onnxruntime: same latents, faster on CPU)."""
    tensorboard: str | None = None
    """TensorBoard log folder (SB3's tensorboard_log); needs the tensorboard package."""
    checkpoint_every: int = 10_000
    """Save model + replay buffer every this many env steps (resume point); 0: never."""
    resume: bool = True
    """Continue from the run folder's last checkpoint if there is one."""


def policy_for(obs: str) -> str:
    """SB3 policy of an observation kind: ``CnnPolicy`` on pixels, ``MlpPolicy`` on vectors."""
    return "CnnPolicy" if obs == "pixels" else "MlpPolicy"


def make_env(cfg: SACConfig, seed_offset: int = 0) -> gym.Env:
    """The env the agent sees for ``cfg.obs`` (same simulator and reward for all)."""
    import tcwm_gym  # noqa: F401  (registers the ids)
    from tcwm_gym.envs.baseline_obs import FrozenEmbeddingObservation, PixelObservation, StateObservation
    from tcwm_gym.envs.task_env import TaskEnv

    if cfg.frame_stack < 1 or (cfg.frame_stack > 1 and cfg.obs != "pixels"):
        raise ValueError(f"frame_stack={cfg.frame_stack} must be >= 1, and > 1 only with --obs pixels "
                         "(latents stack with --history)")
    kw: dict[str, Any] = {}
    if cfg.max_episode_steps:
        kw["max_episode_steps"] = cfg.max_episode_steps
    if cfg.obs == "latent":
        from tcwm_gym.envs.factory import make_latent_env

        return make_latent_env(cfg.task, checkpoint=cfg.checkpoint, latent=cfg.latent, history=cfg.history,
                               encoder_backend=cfg.encoder_backend, **kw)
    base = TaskEnv(cfg.task, **kw)
    if cfg.obs == "state":
        return StateObservation(base)
    if cfg.obs == "pixels":
        pix = PixelObservation(base, size=cfg.pixel_size)
        return pix if cfg.frame_stack == 1 else stack_frames(pix, cfg.frame_stack)
    from tcwm_gym.encoders import load_encoder

    return FrozenEmbeddingObservation(base, load_encoder("efficientnet-lite0", backend=cfg.encoder_backend))


def stack_frames(env: gym.Env, k: int) -> gym.Env:
    """The last ``k`` frames of an ``(S, S, 3)`` uint8 env as one channel-first ``(3k, S, S)`` image.

    Gymnasium's ``FrameStackObservation`` (the reset frame pads the first steps), reshaped to
    the channel-first image space SB3's ``CnnPolicy`` takes as is (no ``VecTransposeImage``).
    """
    from gymnasium.wrappers import FrameStackObservation, TransformObservation

    h, w, c = env.observation_space.shape
    space = spaces.Box(0, 255, (k * c, h, w), dtype=np.uint8)

    def channels_first(frames: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(np.asarray(frames).transpose(0, 3, 1, 2).reshape(space.shape))

    return TransformObservation(FrameStackObservation(env, k), channels_first, space)


def evaluate_policy_returns(model: Any, env: gym.Env, episodes: int, seed: int) -> list[float]:
    """Deterministic-policy returns on ``episodes`` seeded episodes."""
    returns = []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        done, total = False, 0.0
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, r, term, trunc, _ = env.step(action)
            total += float(r)
            done = term or trunc
        returns.append(total)
    return returns


def tensorboard_dir(cfg: SACConfig) -> str | None:
    """``cfg.tensorboard``, checked: the tensorboard package must be importable.

    Raises:
        ImportError: a log folder was asked for but tensorboard is not installed (one line
            naming the install command).
    """
    if cfg.tensorboard is None:
        return None
    if importlib.util.find_spec("tensorboard") is None:
        raise ImportError(f"--tensorboard needs the tensorboard package: run `{TENSORBOARD_HINT}`")
    return str(cfg.tensorboard)


def train_sac(cfg: SACConfig) -> dict[str, Any]:
    """Train SAC, evaluating every ``eval_every`` steps; returns the learning curve.

    Resumable: every ``checkpoint_every`` env steps the model, replay buffer and curve are saved
    under ``OUT/ckpt`` (:func:`save_checkpoint`); ``evaluations.csv`` is rewritten after every
    evaluation, so a killed run keeps its curve. With ``resume`` a later call continues from
    the last checkpoint (``learn(..., reset_num_timesteps=False)``: SB3's ``learning_starts`` and
    the evaluation schedule count total steps, so they carry over). Training resumes on a fresh
    episode: SB3's ``load`` drops ``_last_obs``, so ``learn`` resets the env, and the env, torch
    and numpy RNGs are re-seeded with ``seed + num_timesteps`` (recorded as ``resume_seed`` in
    ``state.json``); a resumed run is therefore valid but not bit-identical to an uninterrupted
    one. A finished run (``model.zip`` and a curve that reaches ``total_steps``) returns its
    stored curve without training; the checkpoint is deleted once a run finishes (the replay
    buffer can take gigabytes).

    Returns:
        ``task``, ``obs``, ``seed``, ``curve`` (``step``, ``return_mean``, ``return_std``,
        ``wall_s``: run time so far, summed over resumed sessions), ``final_return``,
        ``num_timesteps``, ``resumed_from`` (the checkpoint's step; 0 for a fresh run, ``total_steps``
        for a finished one returned as stored) and
        ``wall_s`` (the whole run's time).

    Raises:
        CheckpointError: a corrupt or incomplete checkpoint, or a run folder holding a run
            with other :data:`RESUME_FIELDS` (one line naming the fix).
    """
    import torch
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback

    if cfg.checkpoint_every < 0:
        raise ValueError(f"checkpoint_every must be >= 0, got {cfg.checkpoint_every}")
    tb_dir = tensorboard_dir(cfg)  # fail before building envs, not after
    torch.set_num_threads(cfg.threads)
    out = Path(cfg.out)
    ckpt = out / "ckpt"
    result = {"task": cfg.task, "obs": cfg.obs, "seed": cfg.seed}
    if cfg.resume and ((ckpt / "state.json").exists() or (out / "model.zip").exists()):
        check_same_run(out, cfg, RESUME_FIELDS)
        if (curve := finished_curve(out, cfg.total_steps)) is not None:
            log.info("%s: finished run, returning its stored curve", out)
            return {**result, "curve": curve, "final_return": curve[-1]["return_mean"],
                    "num_timesteps": cfg.total_steps, "resumed_from": cfg.total_steps, "wall_s": curve[-1]["wall_s"]}
    if not cfg.resume:
        shutil.rmtree(ckpt, ignore_errors=True)
    for stale in [out / "model.zip", *ckpt.glob("*.tmp*")]:  # an old final model; temp files of a killed save
        stale.unlink(missing_ok=True)
    write_text_atomic(out / "config.json", json.dumps(asdict(cfg), indent=2))
    env, eval_env = make_env(cfg), make_env(cfg)
    try:
        loaded = load_checkpoint(ckpt, env, tensorboard_log=tb_dir) if cfg.resume else None
        if loaded is None:
            env.reset(seed=cfg.seed)
            env.action_space.seed(cfg.seed)
            model = SAC(policy_for(cfg.obs), env, learning_rate=cfg.learning_rate, buffer_size=cfg.buffer_size,
                        learning_starts=cfg.learning_starts, batch_size=cfg.batch_size,
                        gradient_steps=cfg.gradient_steps, seed=cfg.seed, verbose=0, device="auto",
                        tensorboard_log=tb_dir)
            curve: list[dict[str, float]] = []
            done, wall_before = 0, 0.0
        else:
            model, state = loaded
            curve, done, wall_before = state["curve"], model.num_timesteps, float(state.get("wall_s", 0.0))
            model.set_random_seed(int(state.get("resume_seed", cfg.seed + done)))
            log.info("%s: resuming from the checkpoint at step %d of %d", out, done, cfg.total_steps)
        t0 = time.monotonic()

        def evaluate(step: int) -> dict[str, float]:
            rets = evaluate_policy_returns(model, eval_env, cfg.eval_episodes, seed=10_000 + cfg.seed)
            curve.append({"step": step, "return_mean": float(np.mean(rets)), "return_std": float(np.std(rets)),
                          "wall_s": wall_before + time.monotonic() - t0})
            write_curve(out / "evaluations.csv", curve)
            return curve[-1]

        class _EvalAndCheckpoint(BaseCallback):
            def _on_step(self) -> bool:
                n = self.num_timesteps
                if n % cfg.eval_every == 0:
                    last = evaluate(n)
                    self.logger.record("eval/return_mean", last["return_mean"])
                    self.logger.record("eval/return_std", last["return_std"])
                    self.logger.dump(n)  # SB3 dumps only at episode ends otherwise
                    log.info("step %d: eval return %.1f ± %.1f", n, last["return_mean"], last["return_std"])
                if cfg.checkpoint_every and n % cfg.checkpoint_every == 0 and n < cfg.total_steps:
                    save_checkpoint(self.model, ckpt, {"num_timesteps": n, "curve": curve, "resume_seed": cfg.seed + n,
                                                       "wall_s": wall_before + time.monotonic() - t0})
                return True

        if done < cfg.total_steps:
            model.learn(total_timesteps=cfg.total_steps - done, callback=_EvalAndCheckpoint(),
                        progress_bar=cfg.progress, reset_num_timesteps=done == 0,
                        tb_log_name=f"sac-{cfg.task}-{cfg.obs}-s{cfg.seed}")
        if not curve or curve[-1]["step"] != cfg.total_steps:
            evaluate(cfg.total_steps)
        with atomic_path(out / "model.zip", suffix=".zip") as tmp:
            model.save(tmp)
        write_curve(out / "evaluations.csv", curve)  # with model.zip: the finished-run marker
        shutil.rmtree(ckpt, ignore_errors=True)
    finally:
        env.close()
        eval_env.close()
    return {**result, "curve": curve, "final_return": curve[-1]["return_mean"], "num_timesteps": model.num_timesteps,
            "resumed_from": done, "wall_s": curve[-1]["wall_s"]}


def main(argv: list[str] | None = None) -> int:
    from tcwm_gym.config import add_config_args, config_from_args

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_config_args(p, SACConfig)
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        res = train_sac(config_from_args(SACConfig, args))
    except (TCWMError, ImportError, ValueError, FileNotFoundError) as exc:
        print(f"agents.sac: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({k: res[k] for k in ("task", "obs", "seed", "final_return")}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
