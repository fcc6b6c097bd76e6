"""The shipped default checkpoints: one small TC-WM per task, reproducible with one command.

``tcwm build-default TASK`` collects the task's default dataset, caches its tokens, trains the
``cpu`` profile for a fixed budget, evaluates it on the held-out episodes and copies the best
checkpoint to ``tcwm_gym/assets/checkpoints/<task>.safetensors`` with the recipe and the
held-out metrics in its header. ``gym.make("TCWM-<Task>-v0")`` uses that file.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["DefaultRecipe", "RECIPES", "prepare_default_data", "build_default", "rebuild_command"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class DefaultRecipe:
    """How the default checkpoint of one task is built."""

    episodes: int
    """Accepted episodes collected."""
    max_steps: int | None = None
    """Episode length (None: the task's own)."""
    steps: int = 3000
    """Optimiser steps (always reached; the LR schedule spans them)."""
    lr: float = 5e-4
    """Peak AdamW learning rate."""
    batch_size: int = 64
    """Windows per batch."""
    vis_steps: int = 1500
    """Steps of the visualisation-only pixel decoder."""
    frameskip: int = 5
    """Env steps per model step."""
    proprio_emb_dim: int = 16
    """Width of the proprio embedding joined to every patch token (robosuite's 43-D proprio needs more than 16)."""
    workers: int = 1
    """Collection workers."""
    policy: str | None = None
    """Behaviour policy of the collection (None: the task's own default)."""
    substeps: int = 1
    """PointMaze: MuJoCo steps per env step of the collection (5 = DINO-WM's maze)."""

    def model_overrides(self) -> dict[str, int]:
        """The model-config fields this recipe sets (the rest are the cpu profile's)."""
        return {"frameskip": self.frameskip, "proprio_emb_dim": self.proprio_emb_dim}


# Sized for a 2-core CPU: each build trains 3 000 optimiser steps (~8-12 min at 1 thread on the
# cpu profile; Push-T and Hopper 6 000, whose held-out error was still falling at 3 000: Hopper's
# R² h=1 / h=5 0.80 / 0.47 -> 0.82 / 0.59, benchmarks/results/recipe_trials.md) on enough episodes
# that the held-out error is not an over-fitting artefact.
# Episodes are long enough for 10-step open-loop evaluation (3 history frames + 10 model steps);
# DMC and robosuite use frameskip 2 (scripted manipulation demos end at success, Lift ~35 steps).
# The peak learning rate 2e-3 reaches Wall's held-out NMSE 0.10 several times sooner than 5e-4
# (benchmarks/results/train_speed.md).
RECIPES: dict[str, DefaultRecipe] = {
    "pointmaze": DefaultRecipe(episodes=400, max_steps=100, lr=2e-3),
    "wall": DefaultRecipe(episodes=400, max_steps=100, lr=2e-3),
    "pusht": DefaultRecipe(episodes=200, max_steps=200, lr=2e-3, steps=6000),
    # Uniform random actions, not the noisy SAC expert (whose return filter keeps ~1 in 10 episodes):
    # held-out proprio R² from predicted latents 0.996 / 0.987 (h=1 / h=5) against 0.933 / 0.709, and
    # strict-protocol CEM 36 / 50 against 17 / 50 on the same episodes (benchmarks/results/planning.md).
    "reacher": DefaultRecipe(episodes=80, max_steps=250, frameskip=2, lr=2e-3, policy="random"),
    "cheetah": DefaultRecipe(episodes=80, max_steps=250, frameskip=2, lr=2e-3),
    "hopper": DefaultRecipe(episodes=160, max_steps=250, frameskip=2, lr=2e-3, steps=6000),
    "lift": DefaultRecipe(episodes=100, frameskip=2, lr=2e-3),
    # A 16-d proprio embedding caps a linear read of Can's 43-D proprio from the latent at R² 0.88;
    # 48 lifts it to 0.93 and the R² from the predicted latent from 0.73 to 0.80 (h=1).
    "can": DefaultRecipe(episodes=100, frameskip=2, lr=2e-3, proprio_emb_dim=48),
    "square": DefaultRecipe(episodes=100, frameskip=2, lr=2e-3),
}


def recipe_policy(task: str, recipe: DefaultRecipe) -> str:
    """The behaviour policy a recipe collects with: its own, or the task's default."""
    from tcwm_gym.tasks.registry import task_spec

    return recipe.policy or task_spec(task).default_policy


def check_policy(data: Path, policy: str, want_substeps: int | None = None) -> None:
    """Refuse to reuse a dataset collected with another behaviour policy (or PointMaze substeps) than the recipe's.

    Raises:
        ValueError: the dataset's policy differs (the message names the fix).
    """
    from tcwm_gym.data.dataset import OfflineDataset

    with OfflineDataset(data) as ds:
        found = ds.summary().get("policy")
        substeps = int((ds.meta.get("task_options") or {}).get("substeps", 1))
    if found is not None and found != policy:
        raise ValueError(f"{data} was collected with policy {found!r}, the recipe asks for {policy!r}; "
                         f"use another --work-dir or delete {data.parent}")
    if want_substeps is not None and substeps != want_substeps:
        raise ValueError(f"{data} was collected at {substeps} MuJoCo steps per env step, the recipe asks for "
                         f"{want_substeps}; use another --work-dir or delete {data.parent}")


def prepare_default_data(task: str, work_dir: str | Path = "runs/defaults", seed: int = 0, progress: bool = True,
                         **recipe_overrides: Any) -> tuple[Path, Path]:
    """Collect the task's default dataset and cache its EfficientNet-Lite0 tokens (once).

    Collection resumes but cannot be shared: a second process (another build or benchmark)
    waits for the first one's dataset instead of writing the same partial file.
    """
    from tcwm_gym.atomic import exclusive_lock
    from tcwm_gym.data.collect import CollectConfig, collect
    from tcwm_gym.data.embed import embed_dataset, embedding_path
    from tcwm_gym.encoders import load_encoder

    if task not in RECIPES:
        raise ValueError(f"unknown task {task!r}; choose one of: {', '.join(RECIPES)}")
    recipe = dataclasses.replace(RECIPES[task], **recipe_overrides)
    work = Path(work_dir) / task
    data = work / f"{task}.h5"
    cache = embedding_path(data, "efficientnet-lite0")
    with exclusive_lock(work, wait=True):
        if not data.exists():
            collect(CollectConfig(task=task, episodes=recipe.episodes, max_steps=recipe.max_steps, out=str(data),
                                  seed=seed, workers=recipe.workers, policy=recipe.policy, substeps=recipe.substeps),
                    progress=progress)
        else:
            check_policy(data, recipe_policy(task, recipe), recipe.substeps)
        if not cache.exists():
            embed_dataset(data, load_encoder("efficientnet-lite0"), progress=progress)
    return data, cache


def rebuild_command(task: str, seed: int, overrides: dict[str, Any]) -> str:
    """The ``tcwm build-default`` command that rebuilds a checkpoint, its recipe overrides included
    (a changed recipe is not the shipped one, so its header must say how it differs)."""
    flags = "".join(f" --{k.replace('_', '-')} {v}" for k, v in sorted(overrides.items()))
    return f"tcwm build-default {task} --seed {seed}{flags}"


def build_default(task: str, work_dir: str | Path = "runs/defaults", seed: int = 0, out: str | Path | None = None,
                  progress: bool = True, **recipe_overrides: Any) -> dict[str, Any]:
    """Build (or rebuild) the default checkpoint of ``task``; returns the held-out summary.

    Each stage is skipped when its output already exists, so an interrupted build resumes.
    """
    from tcwm_gym.envs.model_source import default_checkpoint
    from tcwm_gym.world_model.checkpoint import read_checkpoint, read_header, save_checkpoint
    from tcwm_gym.evaluation.evaluate import evaluate
    from tcwm_gym.world_model.train import TrainConfig, train

    data, cache = prepare_default_data(task, work_dir, seed, progress, **recipe_overrides)
    recipe = dataclasses.replace(RECIPES[task], **recipe_overrides)
    run = Path(work_dir) / task / "run"
    if not (run / "best.safetensors").exists() or not (run / "best.json").exists():
        cfg = TrainConfig(dataset=str(data), out=str(run), seed=seed, steps=recipe.steps, lr=recipe.lr,
                          batch_size=recipe.batch_size, threads=1, vis_steps=recipe.vis_steps,
                          resume=(run / "train_state.pt").exists())
        train(cfg, recipe.model_overrides(), progress=progress)
    elif "visual_decoder" not in (head := read_header(run / "best.safetensors")) and recipe.vis_steps > 0:
        # A finished run whose pictures were never fitted (trained with --vis-steps 0).
        from tcwm_gym.evaluation.visual import train_visual_decoder

        ckpts = [run / n for n in ("last.safetensors", "best.safetensors")]
        train_visual_decoder(ckpts, data, cache, head["train"]["train_episodes"], steps=recipe.vis_steps, seed=seed,
                             progress=progress)
    metrics = evaluate(run / "best.safetensors", data, out_dir=run / "eval", progress=progress)
    weights, head = read_checkpoint(run / "best.safetensors")
    head.pop("format", None)
    head["recipe"] = {"command": rebuild_command(task, seed, recipe_overrides), **dataclasses.asdict(recipe),
                      "seed": seed, "encoder": "efficientnet-lite0", "profile": "cpu"}
    head["metrics"] = {**head.get("metrics", {}), "heldout": metrics["summary"]}
    dest = Path(out) if out else default_checkpoint(task)
    save_checkpoint(dest, weights, head)
    size_mb = dest.stat().st_size / 2**20
    log.info("default checkpoint for %s: %s (%.2f MB)", task, dest, size_mb)
    return {"task": task, "checkpoint": str(dest), "size_mb": size_mb, "heldout": metrics["summary"]}
