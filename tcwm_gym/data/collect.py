"""Collect an offline dataset with a behaviour policy: workers, resume, progress bar."""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterator

import numpy as np
from tqdm.auto import tqdm

from tcwm_gym.data.format import DatasetWriter, Episode

__all__ = ["CollectConfig", "collect", "run_episode", "episode_seed"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CollectConfig:
    """Options of ``tcwm collect``."""

    task: str
    """Task id (see `tcwm tasks`)."""
    episodes: int = 10
    """Number of accepted episodes to collect."""
    max_steps: int | None = None
    """Episode length in task steps (default: the task's own)."""
    policy: str | None = None
    """Behaviour policy (default: the task's recipe; `random` works for every task)."""
    out: str | None = None
    """Output HDF5 path (default: data/<task>.h5)."""
    seed: int = 0
    """Dataset seed; episode k uses a seed derived from (seed, k) only."""
    workers: int = 1
    """Worker processes (spawned, one simulator each)."""
    image_size: int = 128
    """Side of the square RGB frames in pixels."""
    max_attempts: int | None = None
    """Stop after this many attempts even if fewer episodes were accepted (default 5x episodes)."""
    resume: bool = True
    """Continue an interrupted collection of the same settings."""
    policy_kwargs: dict[str, Any] = field(default_factory=dict)
    """Extra keyword arguments for the policy (Python API only)."""
    substeps: int = 1
    """PointMaze: MuJoCo steps per env step (5 = DINO-WM's maze); recorded, and models trained on it plan with it."""

    def __post_init__(self) -> None:
        from tcwm_gym.tasks import TASKS

        if self.task not in TASKS:
            raise ValueError(f"unknown task {self.task!r}; choose one of: {', '.join(TASKS)}")
        if self.episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {self.episodes}")
        if self.workers < 1:
            raise ValueError(f"workers must be >= 1, got {self.workers}")
        if self.max_steps is not None and self.max_steps < 2:
            raise ValueError(f"max_steps must be >= 2, got {self.max_steps}")
        if self.substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {self.substeps}")
        if self.substeps != 1 and self.task != "pointmaze":
            raise ValueError(f"--substeps is a PointMaze option (DINO-WM's maze steps MuJoCo 5 times); "
                             f"{self.task} has none")

    @property
    def task_options(self) -> dict[str, Any]:
        """Task constructor options beyond the image size (empty for the tasks' defaults)."""
        return {} if self.substeps == 1 else {"substeps": self.substeps}


def episode_seed(dataset_seed: int, index: int) -> int:
    """The seed of attempt ``index``: depends on the dataset seed and the index only."""
    return int(np.random.SeedSequence([dataset_seed, index]).generate_state(1)[0])


# One task + policy per worker process, built on first use (robosuite takes seconds).
_WORKER: dict[str, Any] = {}


def _worker_objects(task_name: str, policy_name: str, image_size: int, policy_kwargs: dict,
                    task_kwargs: dict | None = None) -> tuple:
    from tcwm_gym.policies import make_policy
    from tcwm_gym.tasks import make_task

    task_kwargs = task_kwargs or {}
    key = (task_name, policy_name, image_size, tuple(sorted(policy_kwargs.items())), tuple(sorted(task_kwargs.items())))
    if _WORKER.get("key") != key:
        if "task" in _WORKER:
            _WORKER["task"].close()
        _WORKER["task"] = make_task(task_name, image_size=image_size, **task_kwargs)
        _WORKER["policy"] = make_policy(task_name, policy_name, **policy_kwargs)
        _WORKER["key"] = key
    return _WORKER["task"], _WORKER["policy"]


def run_episode(
    task_name: str, policy_name: str, image_size: int, max_steps: int, index: int, seed: int,
    policy_kwargs: dict | None = None, task_kwargs: dict | None = None,
) -> Episode:
    """Roll out one episode and record frames, proprio, actions, states, rewards, probes."""
    task, policy = _worker_objects(task_name, policy_name, image_size, policy_kwargs or {}, task_kwargs)
    task.reset(seed=seed)
    policy.reset(task, np.random.default_rng(seed))
    frames, proprio, actions, states, rewards = [], [], [], [], []
    probes: dict[str, list[np.ndarray]] = {}
    for _ in range(max_steps):
        frames.append(task.render())
        proprio.append(task.proprio())
        states.append(task.get_state())
        for k, v in task.probe_groups().items():
            probes.setdefault(k, []).append(v)
        action = np.asarray(policy.act(task), dtype=np.float32)
        result = task.step(action)
        actions.append(action)
        rewards.append(result.reward)
        if result.terminated:
            break
    success = bool(task.is_success(None)) if task.spec.intrinsic_success else None
    ep = Episode(
        index=index,
        seed=seed,
        frames=np.stack(frames),
        proprio=np.stack(proprio).astype(np.float32),
        actions=np.stack(actions),
        states=np.stack(states),
        rewards=np.asarray(rewards, dtype=np.float32),
        probes={k: np.stack(v) for k, v in probes.items()},
        success=success,
    )
    ep.accepted = bool(policy.accept(ep.episode_return, success))
    return ep


def _job(args: tuple) -> Episode:
    return run_episode(*args)


def _attempts(start: int, stop: int, done: set[int]) -> Iterator[int]:
    for k in range(start, stop):
        if k not in done:
            yield k


def collect(cfg: CollectConfig, progress: bool = True) -> Path:
    """Collect ``cfg.episodes`` accepted episodes into an HDF5 file; returns its path.

    Attempts are run in index order (in parallel with ``workers > 1``) and written as they
    finish. An interrupted run leaves ``<out>.partial``; running the same command again
    resumes it. Policies with a dataset-level filter (the DMC return filter) are applied
    when the file is finalised.
    """
    import tcwm_gym
    from tcwm_gym.policies import make_policy
    from tcwm_gym.tasks import task_spec

    spec = task_spec(cfg.task)
    policy_name = cfg.policy or spec.default_policy
    probe_policy = make_policy(cfg.task, policy_name, **cfg.policy_kwargs)  # validates the name early
    max_steps = cfg.max_steps or spec.max_steps
    out = Path(cfg.out or f"data/{cfg.task}.h5")
    meta = {
        "task": cfg.task,
        "policy": policy_name,
        "policy_kwargs": dict(cfg.policy_kwargs),
        "seed": cfg.seed,
        "image_size": cfg.image_size,
        "max_steps": max_steps,
        "camera": spec.camera,
        "render_settings": dict(spec.render_settings),
        "source": spec.source,
        "recipe": spec.recipe,
        "action_dim": spec.action_dim,
        "proprio_dim": spec.proprio_dim,
        "version": tcwm_gym.__version__,
    }
    if cfg.task_options:  # absent for the defaults, so earlier datasets and partials keep their metadata
        meta["task_options"] = cfg.task_options
    writer = DatasetWriter(out, meta, resume=cfg.resume)
    max_attempts = cfg.max_attempts or 5 * cfg.episodes
    accepted = len(writer.accepted_indices())
    done = writer.done_indices()
    bar = tqdm(total=cfg.episodes, initial=min(accepted, cfg.episodes), desc=f"collect {cfg.task}",
               unit="ep", disable=not progress)
    jobs = ((cfg.task, policy_name, cfg.image_size, max_steps, k, episode_seed(cfg.seed, k), cfg.policy_kwargs,
             cfg.task_options)
            for k in _attempts(0, max_attempts, done))
    try:
        if accepted < cfg.episodes:
            if cfg.workers == 1:
                results: Iterator[Episode] = map(_job, jobs)
                pool = None
            else:
                # spawn: fork after torch/MuJoCo-GL initialisation hangs or crashes.
                pool = mp.get_context("spawn").Pool(cfg.workers, initializer=_worker_init)
                results = pool.imap(_job, jobs)
            try:
                for ep in results:
                    writer.add(ep)
                    if ep.accepted:
                        accepted += 1
                        bar.update(1)
                    bar.set_postfix(attempts=len(writer.done_indices()))
                    if accepted >= cfg.episodes:
                        break
            finally:
                if pool is not None:
                    pool.terminate()
                    pool.join()
    except BaseException:
        writer.close()
        bar.close()
        raise
    bar.close()
    attempts = len(writer.done_indices())
    if accepted < cfg.episodes:
        log.warning("only %d of %d episodes accepted after %d attempts", accepted, cfg.episodes, attempts)
    # Keep only the first `episodes` accepted attempts so the result is worker-independent.
    keep = writer.accepted_indices()[: cfg.episodes]
    drop = set(writer.accepted_indices()) - set(keep)
    returns = writer.returns()
    stats: dict[str, Any] = {"attempts": attempts, "accepted": len(keep),
                             "acceptance_rate": len(keep) / max(1, attempts)}
    mask = probe_policy.dataset_filter(np.array([returns[i] for i in keep])) if keep else None
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        drop |= {i for i, m in zip(keep, mask) if not m}
        stats.update(filtered_out=int((~mask).sum()), return_median=float(np.median([returns[i] for i in keep])))
    stats["return_mean_kept"] = float(np.mean([returns[i] for i in keep if i not in drop])) if keep else 0.0
    path = writer.finalize(drop=drop, extra_meta={"policy_stats": stats, "config": _jsonable(asdict(cfg))})
    log.info("wrote %s: %s", path, stats)
    return path


def _worker_init() -> None:
    # One thread per worker: two threads per process on a busy 2-core machine spin.
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - torch is a dependency
        pass


def _jsonable(d: dict) -> dict:
    return {k: (v if isinstance(v, (int, float, str, bool, type(None), dict, list)) else str(v)) for k, v in d.items()}
