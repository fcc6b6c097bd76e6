"""How LDP success depends on the plans sampled per replanning: the kept planning rows by K.

Usage:
    python -m benchmarks.ldp_samples

Reads the kept rows of :mod:`benchmarks.planning` and, for every trained diffusion planner that was
evaluated at more than one K (rows ``ldp[-nogoal]`` for one plan and ``ldp[-nogoal]-k<K>`` for the medoid
of K, the same settings id, so the same trained planner, episodes and noise streams), gives one line per
K pooled over the model seeds evaluated at *every* K of that planner: a paired comparison, never one K's
lucky seed against another K's unlucky one. Nothing is run here; each line carries its source rows'
machines, seeds, commits and settings.

Writes ``benchmarks/results/ldp_samples.{csv,md}`` and ``ldp_samples.png`` (pooled success with its 95 %
Wilson interval and each seed's success against K, and time per plan against K).
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Any

from agents.common import wilson_interval
from benchmarks.common import RESULTS, group_rows, kept_rows, write_results
from benchmarks.planning import ldp_selection, ldp_variant
from benchmarks.planning_tables import current, max_load

__all__ = ["sample_rows", "plot", "main"]

log = logging.getLogger(__name__)


def _join(values: list[Any]) -> str:
    """Distinct values in first-seen order, ``; ``-joined (one machine or commit for most lines)."""
    return "; ".join(str(v) for v in dict.fromkeys(values))


def _ldp_rows(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The LDP rows of ``rows``, each with its trained planner's name (``_base``) and K (``_k``) added."""
    out = []
    for r in rows:
        try:
            base, k = ldp_variant(r["planner"])
        except ValueError:  # not an LDP row (CEM, retrieval, random actions, ...)
            continue
        if ldp_selection(r["planner"]) != "medoid":  # K is compared at one choice rule, the medoid
            continue
        out.append({**r, "_base": base, "_k": k or 1})
    return out


def sample_rows(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One line per (planner, K) for every planner evaluated at two or more K, pooled over the common seeds.

    Args:
        rows: kept planning rows (any planner; the non-LDP ones are ignored).

    Returns:
        Lines sorted by task, planner and K; empty when no planner has two K.
    """
    out = []
    for (task, protocol, base, method, settings_id), sel in group_rows(
            _ldp_rows(rows), "task", "protocol", "_base", "method", "settings_id").items():
        by_k = group_rows(sel, "_k")
        if len(by_k) < 2:
            continue
        seeds = sorted(set.intersection(*({int(r["wm_seed"]) for r in g} for g in by_k.values())))
        if not seeds:
            log.info("%s %s %s: no model seed was evaluated at every K; left out", task, protocol, base)
            continue
        for (k,), group in sorted(by_k.items()):
            use = sorted((r for r in group if int(r["wm_seed"]) in seeds), key=lambda r: int(r["wm_seed"]))
            wins, n = sum(int(r["successes"]) for r in use), sum(int(r["episodes"]) for r in use)
            low, high = wilson_interval(wins, n)
            out.append({"task": task, "protocol": protocol, "planner": base, "method": method,
                        "budget": use[0]["budget"], "settings_id": settings_id, "plans_sampled": k,
                        "seeds": " ".join(str(s) for s in seeds),
                        "per_seed": ", ".join(f"{r['successes']} / {r['episodes']}" for r in use),
                        "successes": wins, "episodes": n, "success": round(wins / n, 4) if n else float("nan"),
                        "ci95_low": round(low, 4), "ci95_high": round(high, 4),
                        "time_per_plan_s": round(sum(float(r["time_per_plan_s"]) for r in use) / len(use), 3),
                        "env_steps_mean": round(sum(float(r["env_steps_mean"]) for r in use) / len(use), 1),
                        "max_load1": max_load(use),
                        "machine": _join([r["machine"] for r in use]), "commit": _join([r["commit"] for r in use]),
                        "settings": use[-1]["settings"]})
    return out


def plot(lines: list[dict[str, Any]], rows: list[dict[str, Any]], path: Path) -> None:
    """Success (pooled, with its interval, and per seed) and time per plan against K, one colour per planner."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9.0, 3.6))
    FigureCanvasAgg(fig)
    ax_s, ax_t = fig.subplots(1, 2)
    keys = ("task", "protocol", "planner", "method", "settings_id")
    runs = group_rows(_ldp_rows(rows), "task", "protocol", "_base", "method", "settings_id")
    for c, (key, sel) in enumerate(group_rows(lines, *keys).items()):
        ks = [x["plans_sampled"] for x in sel]
        p = [x["success"] for x in sel]
        err = [[a - x["ci95_low"] for a, x in zip(p, sel)], [x["ci95_high"] - a for a, x in zip(p, sel)]]
        ax_s.errorbar(ks, p, yerr=err, color=f"C{c}", marker="o", capsize=3, label=f"{key[0]} {key[2]} (pooled)")
        for seed in sel[0]["seeds"].split():
            mine = sorted((r["_k"], int(r["successes"]) / int(r["episodes"])) for r in runs[key]
                          if str(r["wm_seed"]) == seed)
            ax_s.plot([k for k, _ in mine], [s for _, s in mine], color=f"C{c}", alpha=0.35, lw=0.8)
        ax_t.plot(ks, [x["time_per_plan_s"] for x in sel], color=f"C{c}", marker="o")
    ticks = sorted({x["plans_sampled"] for x in lines})
    for ax, title in ((ax_s, "success (95 % Wilson; thin: one model seed)"),
                      (ax_t, "time per plan [s] (at the rows' loads)")):
        ax.set_xscale("log", base=2)
        ax.set_xticks(ticks, [str(k) for k in ticks])
        ax.set_xlabel("plans sampled per replanning (K; medoid executed)")
        ax.set_title(title, fontsize=9)
    ax_s.set_ylim(0.0, 1.0)
    ax_t.set_ylim(bottom=0.0)
    ax_s.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    """Rebuild the table and figure from the kept planning rows; returns the table's lines."""
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    rows = current(kept_rows("planning"))
    lines = sample_rows(rows)
    if not lines:
        log.info("no trained planner has kept rows at two or more K yet")
        return lines
    notes = ("Success of one trained diffusion planner (one settings id) by the plans it samples per replanning "
             "(K = 1: its own sample; K > 1: the medoid of K executed), pooled over the model seeds evaluated at "
             "every K, the same 50 episodes and noise streams per seed. Machine, commit and settings are the "
             "source rows'; timings are theirs, at the loads stated.")
    write_results("ldp_samples", lines, "LDP success by plans sampled per replanning", notes)
    plot(lines, rows, RESULTS / "ldp_samples.png")
    return lines


if __name__ == "__main__":
    main()
