"""Which checkpoints the planning benchmark plans through: world-model benchmark runs or shipped ones.

``--wm-runs DIR`` names run folders ``DIR/<task>/<method>-s<seed>/best.safetensors`` (the world-model
benchmark's); ``--wm-runs shipped`` the package's own checkpoints (seed 0) and their seed rebuilds
(``benchmarks/checkpoints/<task>-s<k>``) and the baselines trained on the same data
(``benchmarks/checkpoints/<task>-<method>-s<k>``); ``--wm-runs shipped:RECIPE`` a changed recipe's
(``benchmarks/checkpoints/<task>-RECIPE-s<k>``). Shipped checkpoints are linked under ``runs/shipped*/`` so that
plan logs land beside the links, never inside the installed package or the committed folder.
"""

from __future__ import annotations

from pathlib import Path

from benchmarks.common import SEED_CHECKPOINTS

__all__ = ["SHIPPED_RUNS", "checkpoint", "shipped_run", "baseline_command", "recipe_run", "recipe_of", "seed_checkpoint"]

SHIPPED_RUNS = Path("runs/shipped")
"""Where ``--wm-runs shipped`` links the package's checkpoints."""


def recipe_of(wm_runs: str | Path) -> str | None:
    """The changed recipe ``--wm-runs shipped:RECIPE`` names (``None`` for any other ``--wm-runs``)."""
    text = str(wm_runs)
    return text.split(":", 1)[1] if text.startswith("shipped:") else None


def checkpoint(wm_runs: str | Path, task: str, model: str, seed: int) -> Path:
    """The world-model benchmark's checkpoint of ``model`` on ``task`` for ``seed``.

    Raises:
        FileNotFoundError: the world-model benchmark has not trained it yet.
    """
    if str(wm_runs) == "shipped":
        return shipped_run(task, model, seed)
    if (recipe := recipe_of(wm_runs)) is not None:
        return recipe_run(task, model, seed, recipe)
    path = Path(wm_runs) / task / f"{model}-s{seed}" / "best.safetensors"
    if not path.exists():
        raise FileNotFoundError(f"{path} missing: run `python -m benchmarks.world_model --tasks {task} "
                                f"--variants {model} --seeds {seed}` first")
    return path


def shipped_run(task: str, model: str, seed: int, root: str | Path = SHIPPED_RUNS) -> Path:
    """``--wm-runs shipped``: the package's checkpoint of ``task`` linked as ``<root>/<task>/tcwm-s0/best.safetensors``.

    Seed 0 is the shipped checkpoint; seed ``k > 0`` is the same recipe rebuilt with ``tcwm build-default TASK
    --seed k`` (its own data, split and training), committed as ``benchmarks/checkpoints/<task>-s<k>.safetensors``
    so that rows run on it can be re-run from any checkout. A baseline method (``dinowm``, ``muzero``) is the
    same data, split, seed, step budget and learning rate trained with that method, committed as
    ``benchmarks/checkpoints/<task>-<method>-s<k>.safetensors`` (the baseline the shipped model is compared
    with in planning). The plan logs land next to the links, never inside the installed package.

    Raises:
        FileNotFoundError: the checkpoint is not built yet (the message gives the command that builds it).
    """
    from tcwm_gym.envs.model_source import default_checkpoint

    if model != "tcwm":
        src = seed_checkpoint(task, seed, model)
        if not src.exists():
            raise FileNotFoundError(f"{src} missing: --wm-runs shipped holds TC-WM and the committed baselines; "
                                    f"train {model} on {task}'s default data with `{baseline_command(task, model, seed)}` "
                                    f"and copy the run's best.safetensors and best.json to {src.with_suffix('.*')}, "
                                    "or pass --methods tcwm")
        return _linked(src, Path(root) / task / f"{model}-s{seed}")
    src = default_checkpoint(task) if seed == 0 else seed_checkpoint(task, seed)
    if not src.exists():
        extra = "" if seed == 0 else f" --seed {seed} --work-dir runs/defaults-s{seed} --out {src}"
        raise FileNotFoundError(f"{src} missing: run `tcwm build-default {task}{extra}` first")
    return _linked(src, Path(root) / task / f"tcwm-s{seed}")


def baseline_work(seed: int, recipe: str | None = None) -> str:
    """Work folder of a recipe's default data: ``runs/defaults[-<recipe>][-s<k>]``."""
    return "runs/defaults" + ("" if recipe is None else f"-{recipe}") + ("" if seed == 0 else f"-s{seed}")


def baseline_command(task: str, model: str, seed: int, recipe: str | None = None) -> str:
    """The ``tcwm train`` command that trains ``model`` as the shipped recipe's baseline (or a changed
    ``recipe``'s): that recipe's data (:func:`baseline_work`), seed, step budget, learning rate, batch and the
    model fields the recipe sets (as the world-model benchmark trains its cells)."""
    from tcwm_gym.defaults import RECIPES

    r = RECIPES[task]
    name = task if recipe is None else f"{task}-{recipe}"
    model_flags = "".join(f" --{k.replace('_', '-')} {v}" for k, v in r.model_overrides().items())
    return (f"tcwm train {baseline_work(seed, recipe)}/{task}/{task}.h5 --method {model} --seed {seed} "
            f"--steps {r.steps} --lr {r.lr} --batch-size {r.batch_size}{model_flags} --threads 1 --vis-steps 0 "
            f"--out runs/baselines/{name}-{model}-s{seed}")


def recipe_run(task: str, model: str, seed: int, recipe: str, root: str | Path = SHIPPED_RUNS) -> Path:
    """``--wm-runs shipped:<recipe>``: the shipped recipe changed as ``recipe`` names, e.g. ``random`` (its
    behaviour policy), committed as ``benchmarks/checkpoints/<task>-<recipe>-s<seed>.safetensors`` and linked
    as ``<root>-<recipe>/<task>/tcwm-s<seed>/best.safetensors``. Its rows are their own (:func:`requested`).

    A baseline method is that recipe's data, split, seed and budget trained with the method, committed as
    ``<task>-<recipe>-<method>-s<seed>`` (as :func:`shipped_run`'s baselines are for the shipped recipe).

    Raises:
        FileNotFoundError: the checkpoint is not built yet (the message says how to build it).
    """
    if model != "tcwm":
        src = seed_checkpoint(task, seed, f"{recipe}-{model}")
        if not src.exists():
            raise FileNotFoundError(f"{src} missing: train {model} on the '{recipe}' recipe's data with "
                                    f"`{baseline_command(task, model, seed, recipe)}` "
                                    f"(its data in {baseline_work(seed, recipe)}) and copy the run's best.safetensors and best.json to "
                                    f"{src.with_suffix('.*')}, or pass --methods tcwm")
        return _linked(src, Path(f"{root}-{recipe}") / task / f"{model}-s{seed}")
    src = seed_checkpoint(task, seed, recipe)
    if not src.exists():
        raise FileNotFoundError(f"{src} missing: run `tcwm build-default {task} --seed {seed} "
                                f"--work-dir runs/defaults-{recipe}-s{seed} --out {src}` with the options "
                                f"'{recipe}' stands for (e.g. --policy random) first")
    return _linked(src, Path(f"{root}-{recipe}") / task / f"tcwm-s{seed}")


def _linked(src: Path, run: Path) -> Path:
    """``run/best.safetensors`` (and its ``.json``) linked to ``src``: plan logs land beside the links."""
    run.mkdir(parents=True, exist_ok=True)
    for ext in (".safetensors", ".json"):
        link, target = run / f"best{ext}", src.with_suffix(ext).resolve()
        if target.exists() and not (link.is_symlink() and link.resolve() == target):
            link.unlink(missing_ok=True)
            link.symlink_to(target)
    return run / "best.safetensors"


def seed_checkpoint(task: str, seed: int, recipe: str | None = None) -> Path:
    """Where the seed-``seed`` rebuild of ``task``'s shipped recipe (or of the variant ``recipe``) is kept
    (committed, ~1.5 MB)."""
    return SEED_CHECKPOINTS / (f"{task}-s{seed}.safetensors" if recipe is None else
                               f"{task}-{recipe}-s{seed}.safetensors")
