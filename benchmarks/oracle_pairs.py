"""Model or planner: each planning row's episodes paired with the simulator oracle's on the same episodes.

Usage:
    python -m benchmarks.oracle_pairs

The oracle (:mod:`agents.oracle`) is the same CEM with the simulator as its model, run on the
same episodes (episode seeds) and settings as the model rows beside it. Pairing the two row by
row, episode by episode, splits a model's failures in two:

* ``oracle_only`` — the oracle reaches the goal and the model's planner does not: the model is
  the reason (a perfect model would have succeeded with this planner and budget);
* ``neither`` — the oracle fails too: the planner or its budget is the reason.

``model_only`` counts the episodes the model's planner solves and the oracle does not (a
different planner, e.g. waypoints, or CEM's noise), ``both`` the rest. ``mcnemar_p`` is the
exact two-sided McNemar test on the discordant pairs (``model_only`` against ``oracle_only``):
a paired comparison of the two success rates on the same episodes, sharper than comparing two
Wilson intervals.

Reads the kept rows of :mod:`benchmarks.planning` and their ``episodes.csv``; pairs a model row
with the oracle row of the same task, protocol, settings id and model seed (the oracle samples in
that model's action space with that seed's noise). Groups with two or more seeds also get a
``pooled`` line. Writes ``benchmarks/results/oracle_pairs.{csv,md}``; machine, seed, commit and
settings are the model row's. It runs nothing.
"""

from __future__ import annotations

import argparse
import logging
from math import comb
from typing import Any

from benchmarks.common import group_rows, kept_rows, write_results
from benchmarks.planning import BASELINES, kept_episodes

__all__ = ["PAIRS", "mcnemar_p", "episode_successes", "pair", "pooled", "main"]

PAIRS = ("both", "model_only", "oracle_only", "neither")

log = logging.getLogger(__name__)


def mcnemar_p(b: int, c: int) -> float:
    """Exact two-sided McNemar p-value of ``b`` against ``c`` discordant pairs (binomial, p = 1/2)."""
    n = b + c
    if n == 0:
        return 1.0
    tail = sum(comb(n, k) for k in range(min(b, c) + 1)) / 2 ** n
    return min(1.0, 2 * tail)


def episode_successes(row: dict[str, Any]) -> dict[int, bool] | None:
    """``episode seed -> success`` of one kept row (``None`` where it has no episode table).

    Raises:
        ValueError: the episode table disagrees with the row's success count.
    """
    eps = kept_episodes(row)
    return None if eps is None else {int(e["seed"]): str(e["success"]) == "True" for e in eps}


def pair(model: dict[str, Any], oracle: dict[str, Any]) -> dict[str, Any] | None:
    """The paired counts of one model row and its oracle row over the episodes both ran
    (``None`` where either lacks its episode table: rows kept before the tables existed)."""
    m, o = episode_successes(model), episode_successes(oracle)
    if m is None or o is None:
        return None
    shared = sorted(set(m) & set(o))
    counts = dict.fromkeys(PAIRS, 0)
    for s in shared:
        counts[PAIRS[2 * (not m[s]) + (not o[s])]] += 1
    return _line(model, model["wm_seed"], len(shared), counts,
                 {k: model.get(k, "") for k in ("machine", "seed", "commit", "settings")})


def pooled(lines: list[dict[str, Any]]) -> dict[str, Any]:
    """One ``pooled`` line summing the per-seed lines of one group."""
    counts = {k: sum(int(x[k]) for x in lines) for k in PAIRS}
    meta = {k: " / ".join(dict.fromkeys(str(x[k]) for x in lines)) for k in ("machine", "seed", "commit", "settings")}
    return _line(lines[0], "pooled", sum(int(x["paired_episodes"]) for x in lines), counts, meta)


def _line(row: dict[str, Any], seed: Any, n: int, counts: dict[str, int], meta: dict[str, Any]) -> dict[str, Any]:
    failures = counts["oracle_only"] + counts["neither"]
    return {"task": row["task"], "protocol": row["protocol"], "planner": row["planner"], "method": row["method"],
            "budget": row["budget"], "wm_seed": seed, "paired_episodes": n, **counts,
            "model_successes": counts["both"] + counts["model_only"],
            "oracle_successes": counts["both"] + counts["oracle_only"],
            "model_limited_share": round(counts["oracle_only"] / failures, 3) if failures else "",
            "mcnemar_p": float(f"{mcnemar_p(counts['model_only'], counts['oracle_only']):.2g}"), **meta}


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    """Rebuild the table from the kept planning rows; returns its lines."""
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    rows = kept_rows("planning")
    oracles = {(r["task"], r["protocol"], r["settings_id"], r["wm_seed"]): r for r in rows if r["planner"] == "oracle"}
    lines = []
    for r in rows:
        o = oracles.get((r["task"], r["protocol"], r["settings_id"], r["wm_seed"]))
        if o is not None and r["planner"] not in BASELINES and (line := pair(r, o)) is not None:
            lines.append(line)
    out = []
    for group in group_rows(lines, "task", "protocol", "planner", "method", "budget").values():
        out += group + ([pooled(group)] if len(group) > 1 else [])
    if not out:
        log.info("no kept model row has an oracle row on the same episodes yet")
        return out
    notes = ("Each model row's episodes paired with the simulator oracle's on the same episodes and settings (same "
             "model seed). `oracle_only`: the oracle succeeds and the model's planner fails (the model is the reason); "
             "`neither`: both fail (the planner or its budget is); `model_limited_share` = oracle_only / the model's "
             "failures; `mcnemar_p`: exact two-sided McNemar test of model_only against oracle_only. Machine, seed, "
             "commit and settings are the model row's.")
    write_results("oracle_pairs", out, "Model or planner: planning episodes paired with the oracle's", notes)
    return out


if __name__ == "__main__":
    main()
