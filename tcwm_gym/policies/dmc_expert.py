"""State-based SAC experts: the behaviour policy of the DMC datasets.

The paper rolls out pretrained TD-MPC2 checkpoints, which are not reachable here, so the
package trains its own Stable-Baselines3 SAC expert on the true state (the proprio
vector; reacher's proprio contains ``to_target``, so it suffices) and collects data with
the deterministic expert action plus Gaussian exploration noise. The dataset writer then
keeps the episodes that pass :func:`return_filter` (the paper's 0.75 x median rule).

Experts live in ``tcwm_gym/assets/experts/{task}_sac.zip`` (+ ``.json`` with the training
record); the environment variable ``TCWM_EXPERT_DIR`` points elsewhere.

Example:
    Train one (about 5-10 minutes on one CPU core)::

        python -m tcwm_gym.policies.dmc_expert reacher --steps 40000

    and collect with it::

        >>> policy = DMCExpertPolicy(task="reacher", noise=0.2)  # doctest: +SKIP
"""

from __future__ import annotations

import argparse
import io
import json
import logging
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from tcwm_gym.policies.base import Policy
from tcwm_gym.policies.state_env import TaskStateEnv
from tcwm_gym.tasks.base import Task
from tcwm_gym.tasks.dmc import ACTION_REPEAT
from tcwm_gym.atomic import write_bytes_atomic

__all__ = ["DMCExpertPolicy", "return_filter", "train_expert", "expert_dir", "default_expert_path"]

log = logging.getLogger(__name__)

EXPERT_DIR_ENV = "TCWM_EXPERT_DIR"
_DEFAULT_DIR = Path(__file__).resolve().parent.parent / "assets" / "experts"


def expert_dir() -> Path:
    """Directory holding the experts: ``$TCWM_EXPERT_DIR`` or the package assets."""
    env = os.environ.get(EXPERT_DIR_ENV)
    return Path(env) if env else _DEFAULT_DIR


def default_expert_path(task: str) -> Path:
    """Default path of the SAC expert zip of ``task``."""
    return expert_dir() / f"{task}_sac.zip"


def return_filter(returns: np.ndarray) -> np.ndarray:
    """The paper's episode filter: keep return > 0.75 x median (1.25 x median if negative).

    Args:
        returns: episode returns, shape ``(n,)``.

    Returns:
        Boolean mask of the accepted episodes, shape ``(n,)``.
    """
    r = np.asarray(returns, dtype=np.float64).reshape(-1)
    if r.size == 0:
        return np.zeros(0, dtype=bool)
    median = float(np.median(r))
    # With a negative median, 0.75 x median would be *above* the median; 1.25 x keeps
    # the same "not much worse than typical" meaning.
    factor = 0.75 if median >= 0 else 1.25
    keep = r > factor * median
    if median == 0.0:
        # "Exceeds 0.75 x 0" would drop every typical episode of a policy that mostly scores
        # 0 (our hopper expert); keep the episodes that are not below the median instead.
        keep = r >= 0.0
    return keep


def _set_threads() -> None:
    import torch

    torch.set_num_threads(1)  # several processes share 2 cores; see DESIGN.md section 3


class DMCExpertPolicy(Policy):
    """Deterministic SAC expert action on proprio + Gaussian noise, clipped to [-1, 1].

    Args:
        task: task id (``reacher``, ``cheetah``, ``hopper``) or a task object.
        noise: standard deviation of the exploration noise in normalised action units.
        expert_path: SB3 zip to load; defaults to :func:`default_expert_path` of the task.

    Raises:
        FileNotFoundError: if no expert zip exists (the message says how to train one).
        ValueError: for a negative ``noise`` or an expert of the wrong dimensions.
    """

    name = "expert"

    def __init__(self, task: str | Task, noise: float = 0.2, expert_path: str | None = None) -> None:
        from stable_baselines3 import SAC

        name = task if isinstance(task, str) else task.spec.name
        if noise < 0:
            raise ValueError(f"noise must be >= 0, got {noise}")
        path = Path(expert_path) if expert_path is not None else default_expert_path(name)
        if not path.is_file():
            raise FileNotFoundError(
                f"no SAC expert for {name} at {path}; train one with "
                f"`python -m tcwm_gym.policies.dmc_expert {name} --steps N`"
            )
        self.task_name, self.noise, self.path = name, float(noise), path
        self.model = SAC.load(path, device="cpu")
        from tcwm_gym.tasks.registry import task_spec

        spec = task_spec(name)
        obs_shape, act_shape = self.model.observation_space.shape, self.model.action_space.shape
        if obs_shape != (spec.proprio_dim,) or act_shape != (spec.action_dim,):
            raise ValueError(
                f"expert {path} has obs {obs_shape} / action {act_shape}, but {name} needs "
                f"({spec.proprio_dim},) / ({spec.action_dim},); retrain it for {name}"
            )
        self._rng = np.random.default_rng(0)

    def reset(self, task: Task, rng: np.random.Generator) -> None:
        self._rng = rng

    def act(self, task: Task) -> np.ndarray:
        action, _ = self.model.predict(task.proprio(), deterministic=True)
        action = np.asarray(action, dtype=np.float64).reshape(-1)
        if self.noise > 0:
            action = action + self._rng.normal(0.0, self.noise, action.shape)
        return np.clip(action, -1.0, 1.0).astype(np.float32)

    def dataset_filter(self, returns: np.ndarray) -> np.ndarray:
        """The paper's return filter over the collected episodes (see :func:`return_filter`)."""
        return return_filter(returns)


def evaluate(model: Any, task: str, episodes: int, seed: int, noise: float = 0.0) -> np.ndarray:
    """Episode returns of an SB3 model on ``task`` (deterministic action + optional noise)."""
    env = TaskStateEnv(task)
    rng = np.random.default_rng(seed)
    returns = []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            if noise > 0:
                action = np.clip(action + rng.normal(0.0, noise, action.shape), -1.0, 1.0)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += reward
            done = terminated or truncated
        returns.append(total)
    env.close()
    return np.asarray(returns)


def _atomic_write(path: Path, data: bytes) -> None:
    write_bytes_atomic(path, data)  # readers never see a half-written expert


def train_expert(
    task: str,
    total_steps: int,
    seed: int,
    out_path: Path,
    progress: bool = True,
    *,
    learning_starts: int = 5000,
    eval_episodes: int = 5,
    log_every: int = 5000,
) -> dict[str, Any]:
    """Train an SB3 SAC expert on the task's proprio and save it (zip + JSON sidecar).

    Default SAC hyper-parameters (lr 3e-4, batch 256, tau 0.005, gamma 0.99, one gradient
    step per env step, auto entropy), ``net_arch=[256, 256]``, ``learning_starts=5000``.
    The zip is saved without the replay buffer.

    Args:
        task: task id.
        total_steps: environment (task) steps of training.
        seed: seed of SAC and of the training episodes.
        out_path: destination ``*.zip``; the sidecar is ``out_path.with_suffix(".json")``.
        progress: show SB3's progress bar.
        learning_starts: random-action steps before learning.
        eval_episodes: deterministic evaluation episodes after training.
        log_every: log the recent training return every this many steps.

    Returns:
        The training record written to the JSON sidecar.
    """
    import stable_baselines3
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.monitor import Monitor

    if total_steps < 1:
        raise ValueError(f"total_steps must be >= 1, got {total_steps}")
    out_path = Path(out_path)
    if out_path.suffix != ".zip":
        raise ValueError(f"out_path must end in .zip, got {out_path}")
    _set_threads()

    class _LogReturns(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % log_every == 0 and self.model.ep_info_buffer:
                recent = [ep["r"] for ep in list(self.model.ep_info_buffer)[-5:]]
                rate = self.num_timesteps / max(time.perf_counter() - start, 1e-9)
                log.info("%s step %d: recent return %.1f (%.0f steps/s)", task,
                         self.num_timesteps, float(np.mean(recent)), rate)
            return True

    env = Monitor(TaskStateEnv(task))
    env.reset(seed=seed)
    model = SAC(
        "MlpPolicy",
        env,
        learning_starts=learning_starts,
        buffer_size=max(total_steps, 1),
        batch_size=256,
        train_freq=1,
        gradient_steps=1,
        policy_kwargs={"net_arch": [256, 256]},
        seed=seed,
        device="cpu",
        verbose=0,
    )
    start = time.perf_counter()
    model.learn(total_timesteps=total_steps, callback=_LogReturns(), progress_bar=progress)
    wall = time.perf_counter() - start
    env.close()

    returns = evaluate(model, task, eval_episodes, seed=10_000 + seed)
    noisy = evaluate(model, task, eval_episodes, seed=20_000 + seed, noise=0.2)
    buffer = io.BytesIO()
    model.save(buffer, exclude=["replay_buffer"])
    _atomic_write(out_path, buffer.getvalue())
    record = {
        "task": task,
        "steps": int(total_steps),
        "seed": int(seed),
        "learning_starts": int(learning_starts),
        "eval_episodes": int(eval_episodes),
        "eval_return_mean": float(returns.mean()),
        "eval_return_std": float(returns.std()),
        "eval_returns": [float(r) for r in returns],
        "noisy_eval_return_mean": float(noisy.mean()),
        "noisy_eval_return_std": float(noisy.std()),
        "noisy_eval_noise": 0.2,
        "train_wall_s": round(wall, 1),
        "observation": "proprio (true state)",
        "action_repeat": ACTION_REPEAT,
        "sb3_version": stable_baselines3.__version__,
    }
    _atomic_write(out_path.with_suffix(".json"), (json.dumps(record, indent=2) + "\n").encode())
    log.info("%s: saved %s (%.0f kB), eval return %.1f +- %.1f", task, out_path,
             out_path.stat().st_size / 1024, record["eval_return_mean"], record["eval_return_std"])
    return record


def main(argv: list[str] | None = None) -> None:
    """CLI: ``python -m tcwm_gym.policies.dmc_expert TASK --steps N``."""
    parser = argparse.ArgumentParser(description="Train a state-based SAC expert for a DMC task.")
    parser.add_argument("task", choices=["reacher", "cheetah", "hopper"])
    parser.add_argument("--steps", type=int, required=True, help="environment steps of training")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--learning-starts", type=int, default=5000)
    parser.add_argument("--out", type=Path, default=None, help="zip path (default: expert dir)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar (for logs)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    out = args.out if args.out is not None else default_expert_path(args.task)
    train_expert(args.task, args.steps, args.seed, out, progress=not args.no_progress,
                 learning_starts=args.learning_starts)


if __name__ == "__main__":
    main()
