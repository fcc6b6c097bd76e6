"""How manipulation planning episodes fail: the episodes of each kept planning row, by outcome.

Usage:
    python -m benchmarks.episode_breakdown

Reads the kept rows of :mod:`benchmarks.planning` and, for every row whose episode table
carries the robosuite columns of :class:`agents.episode_stats.ReachStats`, sorts its episodes
into five outcomes:

* ``success``;
* ``pushed`` — the grip site never came within 2 cm of the object's centre and the object was
  shoved at least 2 cm over the table (the gripper hit it on the way);
* ``missed`` — never within 2 cm and the object barely moved;
* ``reached_open`` — came within 2 cm but never closed the fingers there;
* ``closed_no_lift`` — closed the fingers within 2 cm of it and still failed.

Writes ``benchmarks/results/episode_breakdown.{csv,md}``: one line per planning row, with that
row's machine, seed, commit and settings (the episodes were run there, not here). Rows run before
the columns existed are left out; ``python -m benchmarks.planning ... --rerun`` evaluates one again.
"""

from __future__ import annotations

import argparse
import logging
from typing import Any

from agents.episode_stats import NEAR_M
from benchmarks.common import kept_rows, write_results
from benchmarks.planning import kept_episodes

__all__ = ["OUTCOMES", "PUSHED_M", "outcome", "breakdown", "main"]

OUTCOMES = ("success", "pushed", "missed", "reached_open", "closed_no_lift")
PUSHED_M = 0.02
"""Object displacement over the table that counts as pushed (metres)."""

log = logging.getLogger(__name__)


def outcome(ep: dict[str, Any]) -> str:
    """The outcome of one episode row (values as read from ``episodes.csv``)."""
    if str(ep["success"]) == "True":
        return "success"
    if float(ep["min_eef_object_m"]) >= NEAR_M:
        return "pushed" if float(ep["object_moved_m"]) >= PUSHED_M else "missed"
    return "closed_no_lift" if int(ep["closed_near_steps"]) > 0 else "reached_open"


def breakdown(row: dict[str, Any]) -> dict[str, Any] | None:
    """Outcome counts of one kept planning row, or ``None`` if its episodes lack the columns."""
    eps = kept_episodes(row)
    if not eps or any(not e.get("min_eef_object_m") for e in eps):
        return None
    counts = {o: 0 for o in OUTCOMES}
    for e in eps:
        counts[outcome(e)] += 1
    return {"task": row["task"], "protocol": row["protocol"], "planner": row["planner"], "method": row["method"],
            "wm_seed": row["wm_seed"], "budget": row["budget"], "episodes": len(eps), **counts,
            "mean_min_eef_object_m": round(sum(float(e["min_eef_object_m"]) for e in eps) / len(eps), 4),
            **{k: row.get(k, "") for k in ("machine", "seed", "commit", "settings")}}


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    """Rebuild the table from the kept planning rows; returns its rows."""
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    rows = [b for r in kept_rows("planning") if (b := breakdown(r)) is not None]
    if not rows:
        log.info("no kept planning row has the manipulation episode columns yet")
        return rows
    notes = (f"Each failed episode of a robosuite planning row by what happened: `pushed` = the grip site never "
             f"came within {NEAR_M * 100:.0f} cm of the object and shoved it >= {PUSHED_M * 100:.0f} cm, `missed` = "
             "never within that distance and the object stayed, `reached_open` = within it but the fingers never "
             "closed there, `closed_no_lift` = closed there and still failed. Machine, seed, commit and settings "
             "are the planning row's.")
    write_results("episode_breakdown", rows, "Manipulation planning episodes by outcome", notes)
    return rows


if __name__ == "__main__":
    main()
