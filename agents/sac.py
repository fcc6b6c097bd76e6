"""Stable-Baselines3 SAC on TC-WM latents (or on a baseline observation), with evaluation.

Usage::

    python -m agents.sac --task reacher --obs latent --total-steps 20000 --out runs/sac-reacher
    python -m agents.sac --task cheetah --obs pixels          # SB3 CnnPolicy on 64 px frames
    python -m agents.sac --task reacher --encoder-backend onnxruntime --tensorboard runs/tb

``--obs`` picks what the agent sees, all on the same simulator and reward:
``latent`` (the TC-WM latent of ``gym.make("TCWM-<Task>-v0")``), ``embedding`` (pooled
frozen-encoder tokens, no world model), ``pixels`` (raw frames, ``CnnPolicy``) and
``state`` (the true proprio/state vector). ``--tensorboard DIR`` passes SB3's
``tensorboard_log`` (losses, episode returns and the periodic evaluation returns);
it needs the optional ``tensorboard`` package (``pip install 'tcwm-gym[tensorboard]'``).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import logging
import os
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

import gymnasium as gym
import numpy as np

from tcwm_gym.atomic import atomic_path
from tcwm_gym.errors import TCWMError

__all__ = ["SACConfig", "make_env", "train_sac", "evaluate_policy_returns", "tensorboard_dir"]

TENSORBOARD_HINT = "pip install 'tcwm-gym[tensorboard]'"

log = logging.getLogger(__name__)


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
    eval_every: int = 2_000
    """Evaluate every this many environment steps."""
    eval_episodes: int = 3
    """Episodes per evaluation (deterministic policy)."""
    seed: int = 0
    """Seed of the env and the agent."""
    out: str = "runs/sac"
    """Output folder: model.zip, evaluations.csv, config.json."""
    progress: bool = True
    """Show SB3's progress bar."""
    threads: int = 1
    """torch CPU threads."""
    encoder_backend: Literal["torch", "onnxruntime"] = "torch"
    """Runtime of the frozen encoder for --obs latent/embedding (onnxruntime: same latents, faster on CPU)."""
    tensorboard: str | None = None
    """TensorBoard log folder (SB3's tensorboard_log); needs the tensorboard package."""


def make_env(cfg: SACConfig, seed_offset: int = 0) -> gym.Env:
    """The env the agent sees for ``cfg.obs`` (same simulator and reward for all)."""
    import tcwm_gym  # noqa: F401  (registers the ids)
    from tcwm_gym.envs.baseline_obs import FrozenEmbeddingObservation, PixelObservation, StateObservation
    from tcwm_gym.envs.task_env import TaskEnv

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
        return PixelObservation(base, size=cfg.pixel_size)
    from tcwm_gym.encoders import load_encoder

    return FrozenEmbeddingObservation(base, load_encoder("efficientnet-lite0", backend=cfg.encoder_backend))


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
    """Train SAC, evaluating every ``eval_every`` steps; returns the learning curve."""
    import torch
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback

    tb_dir = tensorboard_dir(cfg)  # fail before building envs, not after
    torch.set_num_threads(cfg.threads)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(asdict(cfg), indent=2))
    env, eval_env = make_env(cfg), make_env(cfg)
    env.reset(seed=cfg.seed)
    env.action_space.seed(cfg.seed)
    policy = "CnnPolicy" if cfg.obs == "pixels" else "MlpPolicy"
    model = SAC(policy, env, learning_rate=cfg.learning_rate, buffer_size=cfg.buffer_size,
                learning_starts=cfg.learning_starts, batch_size=cfg.batch_size, gradient_steps=cfg.gradient_steps,
                seed=cfg.seed, verbose=0, device="auto", tensorboard_log=tb_dir)
    curve: list[dict[str, float]] = []

    class _Eval(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % cfg.eval_every == 0:
                rets = evaluate_policy_returns(self.model, eval_env, cfg.eval_episodes, seed=10_000 + cfg.seed)
                curve.append({"step": self.num_timesteps, "return_mean": float(np.mean(rets)),
                              "return_std": float(np.std(rets))})
                self.logger.record("eval/return_mean", curve[-1]["return_mean"])
                self.logger.record("eval/return_std", curve[-1]["return_std"])
                self.logger.dump(self.num_timesteps)  # SB3 dumps only at episode ends otherwise
                log.info("step %d: eval return %.1f ± %.1f", self.num_timesteps, curve[-1]["return_mean"],
                         curve[-1]["return_std"])
            return True

    model.learn(total_timesteps=cfg.total_steps, callback=_Eval(), progress_bar=cfg.progress,
                tb_log_name=f"sac-{cfg.task}-{cfg.obs}-s{cfg.seed}")
    if not curve or curve[-1]["step"] != cfg.total_steps:
        rets = evaluate_policy_returns(model, eval_env, cfg.eval_episodes, seed=10_000 + cfg.seed)
        curve.append({"step": cfg.total_steps, "return_mean": float(np.mean(rets)), "return_std": float(np.std(rets))})
    with atomic_path(out / "model.zip", suffix=".zip") as tmp:
        model.save(tmp)
    lines = ["step,return_mean,return_std"] + [f"{c['step']},{c['return_mean']},{c['return_std']}" for c in curve]
    (out / "evaluations.csv").write_text("\n".join(lines) + "\n")
    env.close()
    eval_env.close()
    return {"task": cfg.task, "obs": cfg.obs, "seed": cfg.seed, "curve": curve, "final_return": curve[-1]["return_mean"]}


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
