"""Tables and figure of the planning benchmark: per-run rows and their summary over model seeds.

The summary gives, per (task, protocol, planner, method, settings), the success over model
seeds as ``mean ± std (n=k)`` (sample std) and the success pooled over all episodes with its
95 % Wilson interval. Published numbers sit in their own column, only on rows whose protocol
is the publication's (:data:`ANCHORS`), and are never mixed into ours.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from agents.common import wilson_interval
from benchmarks.common import RESULTS, group_rows, mean_std, rank, write_results
from benchmarks.planning import SCHEMA

__all__ = ["ANCHORS", "anchor", "order", "summarise", "write_tables", "plot"]

log = logging.getLogger(__name__)

ANCHORS: dict[str, tuple[float, str, str, str]] = {
    "pointmaze": (0.98, "cem", "dinowm", "DINO-WM CEM-MPC, Maze (DINOv2 ViT-S 224 px, 2000 traj., GPU CEM)"),
    "wall": (0.96, "cem", "dinowm", "DINO-WM CEM-MPC, Wall (DINOv2 ViT-S 224 px, 1920 traj.)"),
    "reacher": (0.92, "cem", "dinowm", "DINO-WM CEM-MPC, Reach (DINOv2 ViT-S 224 px)"),
    "pusht": (0.90, "cem", "dinowm", "DINO-WM CEM-MPC, Push-T (DINOv2 ViT-S, 18.5k traj., 30 CEM iters)"),
    # The LDP paper rolls its policy out from the env's reset until the task's own success, the
    # strict protocol here (dinowm's mid-demo starts have no counterpart there); it has no goal image.
    "lift": (0.69, "ldp-nogoal", "strict", "LDP paper, Lift (robomimic PH demos, no goal image)"),
    "can": (0.70, "ldp-nogoal", "strict", "LDP paper, Can (robomimic PH demos, no goal image)"),
    "square": (0.46, "ldp-nogoal", "strict", "LDP paper, Square (robomimic PH demos, no goal image)"),
}
"""task -> (published success, planner row it belongs to, protocol it matches, its setup); DESIGN.md §6."""
PLANNERS = ["cem", "waypoint", "waypoint-ctg", "ldp", "ldp-nogoal", "nn", "nn-demo", "nn-actions", "nn-probe", "nn-probe-rel",
            "nn-replay", "nn-demo-replay", "nn-actions-replay", "nn-probe-replay", "nn-probe-rel-replay",
            "nn-replay-open", "nn-demo-replay-open", "nn-actions-replay-open", "nn-probe-replay-open",
            "nn-probe-rel-replay-open", "oracle", "random"]
METHODS = ["tcwm", "dinowm", "simulator", "none"]
PROTOCOLS = ["dinowm", "strict"]

NOTES = ("Ours: EfficientNet-Lite0 at 128 px, our own small datasets (`tcwm info`), cpu-profile world models "
         "trained for the same optimiser-step budget by `benchmarks.world_model` (`wm_steps`: steps done), "
         "episode seeds 99 + k, 1 CPU thread per run. `dinowm` is DINO-WM's protocol and uses **simulator "
         "feedback** (`sim_feedback`: CEM replays its mean plan in the simulator after each iteration); "
         "`strict` has none. `nn` (LDP tasks) is the no-goal LDP's inverse dynamics tracking the next latents of the "
         "nearest training frame, `nn-demo` / `nn-actions` / `nn-probe` of one training demo followed forward, chosen "
         "by its first frame / by the first actions / by the object position (learnt from the demos' recorded states) "
         "a ridge map predicts from it (retrieval; model and data only); `-replay` rows execute the retrieved "
         "demo's recorded actions instead of the IDM's, `ldp...-k<K>` rows sample K plans per replanning and "
         "execute their medoid, `-open` rows follow the demo retrieved "
         "first as it went, `-rel` rows label the demos by the object's offset from the gripper. `oracle` is the "
         "same CEM with the simulator as the model; `random` is uniform random "
         "actions with its own noise stream per model seed. Success over seeds: mean ± sample std (n = seeds); "
         "pooled: all episodes of all seeds with the 95 % Wilson interval. The published column quotes another "
         "setup (DINOv2 ViT-S at 224 px, thousands of trajectories, GPU-scale CEM) and is shown only beside the "
         "protocol it was measured under; it is not comparable one-to-one.")


def anchor(task: str, protocol: str, planner: str, perturb: str = "none") -> tuple[float | str, str]:
    """``(published success, its setup)`` for a summary row, or ``("", "")`` where none applies."""
    if task not in ANCHORS or perturb != "none":
        return "", ""
    value, row_planner, row_protocol, setup = ANCHORS[task]
    return (value, setup) if (planner, protocol) == (row_planner, row_protocol) else ("", "")


def order(row: dict[str, Any]) -> tuple:
    """Table order: task (registry order), protocol, settings, planner, method, seed."""
    from tcwm_gym.tasks import TASKS

    from benchmarks.planning import ldp_variant

    # An LDP row sampling K plans (`ldp-nogoal-k16`) sits right after its one-plan row, its model-checked
    # twin (`-mc`) after it.
    base, k = ldp_variant(row["planner"]) if row["planner"].startswith("ldp") else (row["planner"], None)
    return (rank(row["task"], list(TASKS)), rank(row["protocol"], PROTOCOLS), row["budget"],
            rank(base, PLANNERS), k or 0, row["planner"].endswith("-mc"), rank(row["method"], METHODS),
            row["wm_seed"])


def current(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows of the current schema; any other kept row is left out, and said so."""
    keep = [r for r in rows if r.get("schema") == SCHEMA]
    if len(keep) < len(rows):
        log.warning("%d kept planning rows of another schema left out of the tables", len(rows) - len(keep))
    return keep


def _span(values: list[Any]) -> str:
    """``"250"`` when all equal, else ``"240–250"`` (world-model steps across seeds)."""
    v = sorted({int(x) for x in values})
    return str(v[0]) if len(v) == 1 else f"{v[0]}–{v[-1]}"


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (task, protocol, planner, method, settings): over seeds and pooled over episodes."""
    out = []
    for (task, protocol, planner, method, _), sel in group_rows(
            rows, "task", "protocol", "planner", "method", "settings_id").items():
        n, wins = sum(int(r["episodes"]) for r in sel), sum(int(r["successes"]) for r in sel)
        low, high = wilson_interval(wins, n)
        perturb = sel[0].get("perturb", "none")
        value, setup = anchor(task, protocol, planner, perturb)
        out.append({"task": task, "protocol": protocol, "planner": planner, "method": method,
                    "budget": sel[0]["budget"], "perturb": perturb, "sim_feedback": sel[0]["sim_feedback"],
                    "seeds": len(sel),
                    "success_over_seeds": mean_std(r["success_rate"] for r in sel),
                    "successes": wins, "episodes": n, "success_pooled": wins / n if n else float("nan"),
                    "ci95_low": low, "ci95_high": high,
                    "time_per_plan_s": mean_std(r["time_per_plan_s"] for r in sel),
                    "env_steps_mean": mean_std((r["env_steps_mean"] for r in sel), digits=1),
                    "horizon": sel[0]["horizon"], "execute": sel[0]["execute"], "max_steps": sel[0]["max_steps"],
                    "wm_steps": _span([r["wm_steps"] for r in sel]),
                    "max_load1": max_load(sel),
                    "published": value, "published_setup": setup})
    return out


def max_load(rows: list[dict]) -> float:
    """Highest 1-minute load average any of ``rows`` recorded, at its start or its end (a row that started
    on a quiet machine can end on a busy one)."""
    seen = [float(r[k]) for r in rows for k in ("load1", "load1_start", "load1_end") if r.get(k) not in (None, "")]
    return max(seen) if seen else float("nan")


RUN_COLUMNS = ["task", "protocol", "planner", "method", "wm_seed", "agent_seed", "budget", "perturb", "episodes",
               "successes", "success_rate", "ci95_low", "ci95_high", "time_per_plan_s", "env_steps_mean",
               "sim_feedback", "sim_checks_mean", "horizon", "execute", "max_steps", "wm_steps", "wm_budget",
               "load1_start", "load1", "load1_end", "deviations", "machine", "commit", "settings"]


def write_tables(rows: list[dict[str, Any]]) -> None:
    """``planning.{csv,md}`` (per run), ``planning_summary.{csv,md}`` and ``planning.png``."""
    rows = current(rows)
    if not rows:
        return
    write_results("planning", rows, "Goal-reaching success per run (TC-WM vs DINO-WM, random actions, oracle)",
                  notes=NOTES, columns=RUN_COLUMNS)
    write_results("planning_summary", summarise(rows),
                  "Goal-reaching success over model seeds and pooled over episodes (95 % Wilson interval)",
                  notes=NOTES)
    plot(rows, RESULTS / "planning.png")


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    """Pooled success with its Wilson interval, and time per plan, per (task, protocol, settings)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    summ = summarise(rows)
    groups = list(dict.fromkeys((r["task"], r["protocol"], r["budget"]) for r in summ))  # budget names perturb
    series = list(dict.fromkeys((r["planner"], r["method"]) for r in summ))
    fig = Figure(figsize=(max(6.0, 1.8 * len(groups)), 5.5))
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 1)
    width = 0.8 / max(1, len(series))
    labelled: set[int] = set()
    for r in summ:
        i, j = groups.index((r["task"], r["protocol"], r["budget"])), series.index((r["planner"], r["method"]))
        p = r["success_pooled"]
        label = None if j in labelled else f"{r['planner']} / {r['method']}"
        labelled.add(j)
        axes[0].bar(i + j * width, p, width, yerr=[[p - r["ci95_low"]], [r["ci95_high"] - p]], color=f"C{j}",
                    capsize=3, label=label)
        times = [float(x["time_per_plan_s"]) for x in rows if (x["task"], x["protocol"], x["budget"], x["planner"],
                                                               x["method"]) == (*groups[i], *series[j])]
        axes[1].bar(i + j * width, float(np.mean(times)), width, color=f"C{j}")
    several = len({(t, p) for t, p, _ in groups}) < len(groups)  # name the settings only where they differ
    ticks = [f"{t}\n{p}" + (f"\n{b}" if several else "") for t, p, b in groups]
    for ax, title in zip(axes, ("success pooled over seeds (95 % Wilson interval)", "time per plan [s]")):
        ax.set_xticks([i + 0.4 - width / 2 for i in range(len(groups))], ticks, fontsize=7)
        ax.set_title(title)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":  # python -m benchmarks.planning_tables: rebuild the tables from the kept rows
    from benchmarks.common import kept_rows

    write_tables(kept_rows("planning", order=order))
