"""Shared benchmark plumbing: machine/commit stamps, the quiet-machine guard, CSV + Markdown output."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
from tcwm_gym.atomic import atomic_path, write_text_atomic
from tcwm_gym.provenance import git_commit as commit, load_average, machine

from benchmarks.quiet import QuietGuard, add_quiet_args, loaded_note

RESULTS = Path(__file__).resolve().parent / "results"
SEED_CHECKPOINTS = Path(__file__).resolve().parent / "checkpoints"
"""Seed rebuilds of the shipped recipes (``<task>-s<k>.safetensors``, committed; see its README)."""

__all__ = ["RESULTS", "SEED_CHECKPOINTS", "machine", "commit", "stamp", "write_results", "markdown_table", "keep_row", "kept_row", "kept_rows",
           "group_rows", "mean_std", "rank", "named_paths", "QuietGuard", "add_quiet_args"]


def stamp(seed: int | None, **settings: Any) -> dict[str, Any]:
    """Columns every benchmark row carries: machine, 1-min load average, seed, commit, settings.

    The load average is recorded because other processes on a 2-core machine change timings;
    timed rows put :meth:`QuietGuard.section`'s columns after these (its ``load1`` is the load
    when the timed section started, not when the row was written).
    """
    return {"machine": machine(), "load1": load_average(), "seed": seed, "commit": commit(),
            "settings": " ".join(f"{k}={v}" for k, v in settings.items())}


def markdown_table(rows: list[dict[str, Any]], columns: Iterable[str] | None = None) -> str:
    """Render rows as a GitHub Markdown table (floats to 4 significant digits)."""
    cols = list(columns or rows[0].keys())

    def fmt(v: Any) -> str:
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v)

    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(fmt(r.get(c, "")) for c in cols) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def write_results(name: str, rows: list[dict[str, Any]], title: str, notes: str = "",
                  columns: Iterable[str] | None = None) -> tuple[Path, Path]:
    """Write ``results/<name>.csv`` and ``results/<name>.md``; both atomically.

    Without ``columns`` the columns are every key of any row, in first-seen order (kept rows
    written before a column existed lack it). Rows timed by :class:`QuietGuard` add its note.
    """
    RESULTS.mkdir(parents=True, exist_ok=True)
    cols = list(columns or dict.fromkeys(k for r in rows for k in r))
    notes = " ".join(n for n in (notes, loaded_note(rows)) if n)
    csv_path, md_path = RESULTS / f"{name}.csv", RESULTS / f"{name}.md"
    with atomic_path(csv_path) as tmp, tmp.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    write_text_atomic(md_path, f"# {title}\n\n{notes}\n\n" + markdown_table(rows, cols))
    return csv_path, md_path


def keep_row(name: str, key: str, row: dict[str, Any]) -> Path:
    """Keep one finished row as ``results/<name>_runs/<key>.json`` (small, committed).

    Tables are rebuilt from all kept rows, so a benchmark run for a subset of tasks (or on
    another machine) adds to the table instead of replacing it.
    """
    path = RESULTS / f"{name}_runs" / f"{key}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, json.dumps(row))
    return path


def kept_row(name: str, key: str) -> dict[str, Any] | None:
    """The kept row ``key`` of benchmark ``name``, or None."""
    path = RESULTS / f"{name}_runs" / f"{key}.json"
    return json.loads(path.read_text()) if path.exists() else None


def kept_rows(name: str, order: Any = None) -> list[dict[str, Any]]:
    """All kept rows of benchmark ``name``, sorted by ``order(row)`` when given."""
    rows = [json.loads(p.read_text()) for p in sorted((RESULTS / f"{name}_runs").glob("*.json"))]
    return sorted(rows, key=order) if order else rows


def group_rows(rows: Iterable[dict[str, Any]], *keys: str) -> dict[tuple, list[dict[str, Any]]]:
    """Rows grouped by their values of ``keys``; groups keep first-seen order."""
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in keys), []).append(r)
    return groups


def mean_std(values: Iterable[Any], digits: int = 2) -> str:
    """``"mean ± std (n=k)"`` of the finite values: sample std (ddof 1); ``"nan"`` when there are none."""
    v = np.asarray(list(values), dtype=float)
    v = v[np.isfinite(v)]
    if not len(v):
        return "nan"
    std = float(v.std(ddof=1)) if len(v) > 1 else float("nan")
    return f"{v.mean():.{digits}f} ± {std:.{digits}f} (n={len(v)})"


def rank(value: Any, order: Sequence[Any]) -> int:
    """Position of ``value`` in ``order`` (unknown values sort last): a table-order key."""
    return order.index(value) if value in order else len(order)


def named_paths(items: Iterable[str], flag: str, form: str, example: str) -> dict[str, Path]:
    """``NAME=PATH`` command-line items as a dict (later wins).

    Raises:
        SystemExit: an item without ``=`` or without a path, with ``form`` and ``example`` as the fix.
    """
    out: dict[str, Path] = {}
    for item in items:
        name, sep, path = item.partition("=")
        if not sep or not path:
            raise SystemExit(f"{flag} {item!r}: write {form}, e.g. {example}")
        out[name] = Path(path)
    return out
