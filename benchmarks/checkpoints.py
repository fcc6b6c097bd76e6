"""The shipped default checkpoints against the world-model targets, read from their headers.

Usage::

    python -m benchmarks.checkpoints

Every shipped checkpoint (``tcwm_gym/assets/checkpoints/<task>.safetensors``, built by
``tcwm build-default``) carries its recipe, its training provenance (steps, minutes, threads,
load, commit, date, dataset size) and its held-out metrics (``tcwm eval`` on the validation
episodes). This script collects them into ``results/checkpoints.{csv,md}`` with one column per
target of the world-model issue, so the README's checkpoint table has a row to point at. The
validation curve (``nmse_h1``, and ``r2_h1`` where the build recorded it) of each build that
produced a shipped checkpoint (``runs/defaults/<task>/run/log.csv``) is kept as
``results/checkpoint_curves/<task>_val.csv`` and drawn, every task against its family's h=1 targets, in
``results/checkpoint_curves.png``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path
from typing import Any

from benchmarks.common import RESULTS, SEED_CHECKPOINTS, write_results
from tcwm_gym.atomic import atomic_path

TARGETS: dict[str, tuple[float, float, float, float]] = {
    "navigation": (0.10, 0.35, 0.95, 0.85),
    "pushing": (0.10, 0.35, 0.95, 0.85),
    "dmc": (0.25, 0.60, 0.85, 0.60),
    "manipulation": (0.25, 0.60, 0.85, 0.60),
}
"""Per task family: latent NMSE h=1 / h=5 at most, proprio R² from the predicted latent h=1 / h=5 at least."""

COLUMNS = ["task", "seed", "recipe", "episodes", "frames", "train_windows", "steps", "best_step", "minutes", "threads", "load1", "lr",
           "nmse_h1", "nmse_h5", "r2_h1", "r2_h5", "targets", "meets", "zs_dims", "d_z", "a4_zs_r2", "a4_zc_r2",
           "a4_zs_r2_per_dim", "a4_zc_r2_per_dim", "size_mb", "commit", "date"]


def row_of(path: Path) -> dict[str, Any]:
    """One table row from a shipped checkpoint's header."""
    from tcwm_gym.tasks.registry import task_spec
    from tcwm_gym.world_model.checkpoint import read_header

    head = read_header(path)
    tr, held = head.get("train", {}), head.get("metrics", {}).get("heldout", {})
    size = tr.get("dataset_size", {})
    a4 = held.get("a4_partial_alignment", {})
    fam = task_spec(head["task"]).family
    t = TARGETS.get(fam, (math.nan,) * 4)
    vals = [held.get(k, math.nan) for k in ("latent_nmse_h1", "latent_nmse_h5", "state_r2_proprio_h1",
                                            "state_r2_proprio_h5")]
    vals = [math.nan if v is None else float(v) for v in vals]
    meets = vals[0] <= t[0] and vals[1] <= t[1] and vals[2] >= t[2] and vals[3] >= t[3]
    return {"task": head["task"], "seed": head.get("recipe", {}).get("seed", tr.get("seed")),
            "recipe": recipe_overrides(head), "episodes": size.get("episodes", head.get("recipe", {}).get("episodes")),
            "frames": size.get("frames"), "train_windows": size.get("train_windows"),
            "steps": tr.get("steps", tr.get("step")), "best_step": tr.get("step"),
            "minutes": tr.get("minutes"), "threads": tr.get("threads"), "load1": tr.get("load1"), "lr": tr.get("lr"),
            "nmse_h1": vals[0], "nmse_h5": vals[1], "r2_h1": vals[2], "r2_h5": vals[3],
            "targets": f"<={t[0]} / <={t[1]} / >={t[2]} / >={t[3]}", "meets": bool(meets),
            "zs_dims": len(head.get("task_dims", [])), "d_z": head.get("model", {}).get("d_z"),
            "a4_zs_r2": a4.get("z_s_r2"), "a4_zc_r2": a4.get("z_c_r2"),
            "a4_zs_r2_per_dim": a4.get("z_s_r2_per_dim"), "a4_zc_r2_per_dim": a4.get("z_c_r2_per_dim"),
            "size_mb": round(path.stat().st_size / 2**20, 2), "commit": tr.get("commit"), "date": tr.get("date")}


def recipe_overrides(head: dict[str, Any]) -> str:
    """How a build's recipe differs from its task's shipped recipe today, as ``tcwm build-default`` flags
    (``""``: the shipped recipe).

    Read from the recipe the header records (episodes, steps, behaviour policy; a build that recorded
    no policy used its task's default), so a checkpoint of a recipe that was shipped before it changed
    is named too; headers without those fields: the flags after ``--seed K`` of the rebuild command.
    """
    from tcwm_gym.defaults import RECIPES, recipe_policy
    from tcwm_gym.tasks.registry import task_spec

    rec, task = head.get("recipe") or {}, head.get("task")
    if task in RECIPES and "episodes" in rec and "steps" in rec:
        now = RECIPES[task]
        flags = [f"--{k} {rec[k]}" for k in ("episodes", "steps") if rec[k] != getattr(now, k)]
        policy = rec.get("policy") or task_spec(task).default_policy
        if policy != recipe_policy(task, now):
            flags.append(f"--policy {policy}")
        if rec.get("substeps", 1) != now.substeps:  # PointMaze stepped as DINO-WM's maze
            flags.append(f"--substeps {rec['substeps']}")
        return " ".join(flags)
    words = str(rec.get("command", "")).split()
    return " ".join(words[words.index("--seed") + 2:]) if "--seed" in words else ""


CURVE_COLUMNS = ["step", "minutes", "nmse_h1", "r2_h1", "total"]
"""Validation columns kept per build (``r2_h1`` only in logs of builds that recorded it)."""


def keep_curve(task: str, log_csv: Path) -> Path | None:
    """Copy the validation rows of a build's ``log.csv`` (step, minutes, nmse_h1, r2_h1, total) to the results."""
    if not log_csv.exists():
        return None
    with log_csv.open(newline="") as fh:
        reader = csv.DictReader(fh)
        cols = [c for c in CURVE_COLUMNS if c in (reader.fieldnames or [])]
        rows = [{k: r.get(k, "") for k in cols} for r in reader if r.get("split") == "val"]
    out = RESULTS / "checkpoint_curves" / f"{task}_val.csv"
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp, tmp.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        w.writerows(rows)
    return out


def plot_curves(folder: Path, out: Path) -> Path | None:
    """Draw every kept validation curve (NMSE h=1 and R² h=1 against the step) with its family's h=1 targets.

    Returns:
        The PNG written, or ``None`` when ``folder`` holds no curve.
    """
    from tcwm_gym.tasks.registry import task_spec

    curves = {}
    for path in sorted(folder.glob("*_val.csv")):
        with path.open(newline="") as fh:
            curves[path.name.removesuffix("_val.csv")] = list(csv.DictReader(fh))
    if not curves:
        return None
    from matplotlib import colormaps
    from tcwm_gym.evaluation.figures import new_figure, save_figure

    fig = new_figure(10, 4)
    axes = fig.subplots(1, 2)
    colours = colormaps["tab10"]
    targets: list[dict[float, set[str]]] = [{}, {}]  # per panel: target value -> families it is for
    for i, (task, rows) in enumerate(curves.items()):
        fam = task_spec(task).family
        for k, (col, target) in enumerate((("nmse_h1", TARGETS[fam][0]), ("r2_h1", TARGETS[fam][2]))):
            pts = [(int(r["step"]), float(r[col])) for r in rows if r.get(col) not in (None, "")]
            if pts:
                axes[k].plot(*zip(*pts), "-", lw=1.2, color=colours(i % 10), label=task)
                targets[k].setdefault(target, set()).add(fam)
    for ax, marks in zip(axes, targets):
        for value, fams in marks.items():
            ax.axhline(value, color="0.4", lw=0.8, ls=":")
            ax.annotate(f"target: {', '.join(sorted(fams))}", (1.0, value), xycoords=("axes fraction", "data"),
                        ha="right", va="bottom", fontsize=6, color="0.3")
    axes[0].set_yscale("log")
    axes[0].set_ylabel("latent NMSE, h=1")
    axes[1].set_ylabel("proprio R² from the predicted latent, h=1")
    axes[1].set_title("builds that recorded it", fontsize=8)
    if targets[1]:  # older logs have no r2_h1: no empty legend
        axes[1].legend(fontsize=7, loc="lower right")
    for ax in axes:
        ax.set_xlabel("optimiser step")
    fig.legend(*axes[0].get_legend_handles_labels(), fontsize=7, ncol=len(curves), loc="lower center")
    fig.suptitle("Shipped builds: validation curves (dotted: the h=1 target of each task family)", fontsize=9)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    return save_figure(fig, out)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dir", default=None, help="checkpoint folder (default: the package's assets/checkpoints)")
    p.add_argument("--runs", default="runs/defaults", help="`tcwm build-default` work dir whose training curves are kept")
    args = p.parse_args()
    from tcwm_gym.tasks import TASKS

    folder = Path(args.dir) if args.dir else Path(__file__).resolve().parent.parent / "tcwm_gym/assets/checkpoints"
    rows = [row_of(folder / f"{t}.safetensors") for t in TASKS if (folder / f"{t}.safetensors").exists()]
    for r in rows:
        # Only a run that produced the shipped weights: its header's commit and date match.
        run = Path(args.runs) / r["task"] / "run"
        if r["date"] and (run / "best.json").exists() and json.loads((run / "best.json").read_text()).get(
                "train", {}).get("date") == r["date"]:
            keep_curve(r["task"], run / "log.csv")
    plot_curves(RESULTS / "checkpoint_curves", RESULTS / "checkpoint_curves.png")
    write_results("checkpoints", rows, "Shipped default checkpoints (held-out episodes, from their headers)",
                  columns=COLUMNS,
                  notes="nmse = open-loop latent MSE / latent variance at h model steps; r2 = R² of a proprio probe "
                        "fitted on encoded training latents, applied to predicted latents; targets = NMSE h1 / h5 "
                        "at most, R² h1 / h5 at least; zs_dims = the z^s block selected (of d_z); a4 = ridge R² of "
                        "z^s / z^c -> proprio, 5 folds by episode; steps = the budget, best_step = the step of "
                        "the shipped (lowest validation loss) checkpoint; minutes and load1 at that step. Rows "
                        "without commit predate the step budget (headers of the old trainer).")

    seeds = seed_rows(rows)
    if seeds:
        write_results("checkpoint_seeds", seeds, "Shipped recipes rebuilt with other seeds (held-out episodes)",
                      columns=COLUMNS,
                      notes="Seed 0 is the shipped checkpoint; seed k its recipe rebuilt by `tcwm build-default "
                            "TASK --seed k` (own data, split and training; benchmarks/checkpoints/); `recipe` names "
                            "the options a changed recipe was built with (empty: the shipped recipe). Columns as in "
                            "checkpoints.md.")


def seed_rows(shipped: list[dict[str, Any]], folder: Path | None = None) -> list[dict[str, Any]]:
    """Rows of the TC-WM seed rebuilds in ``benchmarks/checkpoints/`` beside their task's shipped (seed 0) row.

    Baseline checkpoints kept in the same folder (``<task>-dinowm-s<k>``, for planning) are left out: they
    are no rebuild of the shipped recipe and carry no held-out metrics of their own.
    """
    import filecmp

    from tcwm_gym.envs.model_source import default_checkpoint
    from tcwm_gym.world_model.checkpoint import read_header

    folder = folder or SEED_CHECKPOINTS
    def is_shipped(path: Path, task: str) -> bool:  # the shipped file itself: its row is already there
        shipped_file = default_checkpoint(task)
        return shipped_file.is_file() and filecmp.cmp(path, shipped_file, shallow=False)

    def is_tcwm(path: Path) -> bool:  # the DINO-WM baseline checkpoints kept there for planning are no rebuilds
        return read_header(path).get("model", {}).get("method", "tcwm") == "tcwm"

    rows = [(p, row_of(p)) for p in sorted(folder.glob("*-s*.safetensors")) if is_tcwm(p)]
    rebuilt = [r for p, r in rows if not is_shipped(p, r["task"])]
    tasks = {r["task"] for r in rebuilt}
    return sorted([r for r in shipped if r["task"] in tasks] + rebuilt,
                  key=lambda r: (r["task"], r["recipe"], r["seed"] or 0))


if __name__ == "__main__":
    main()
