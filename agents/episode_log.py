"""Finished episodes of a goal-reaching run, kept as they end so a killed run resumes.

A 50-episode planning row takes hours on a small CPU, longer than a working session. The
evaluation (:func:`agents.plan_eval.run_plan_eval`) appends each finished episode's row to
``episodes.partial.jsonl`` in its output folder (one JSON line, flushed and fsynced), and the
frames of the episodes drawn in ``episodes.png`` to ``strip_<k>.npz`` (written atomically).
Re-running the same command reads them back and starts at the first unfinished episode; since
every episode re-seeds its start, goal and planner noise from its own seed, the resumed run
gives the rows an uninterrupted run gives. The first line of the file is a fingerprint of the
settings: a run with other settings starts afresh (with a warning) instead of mixing rows. A
line cut short by a kill is dropped. The files are removed once ``episodes.csv`` is written.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path
from typing import Any

import numpy as np

from tcwm_gym.atomic import atomic_path

__all__ = ["EpisodeLog", "ANY"]

ANY = object()
"""An ``added`` key's requirement meaning "whatever value the current run has"."""

log = logging.getLogger(__name__)

PARTIAL = "episodes.partial.jsonl"
"""File name of the finished-episode rows, in the run's output folder."""


class EpisodeLog:
    """Append-only record of a run's finished episodes (rows and drawn frames).

    Args:
        folder: the run's output folder.
        fingerprint: JSON-able settings that make two runs the same run.
        added: fingerprint keys newer than some logs on disk, each with the value a run must have for
            an older log to count as its own (:data:`ANY`: any value; a tuple of keys: all ``ANY``), e.g.
            a new option's default, the behaviour the older log ran with. A log whose fingerprint
            lacks some of these keys, agrees on all others and meets their requirements is resumed,
            and :meth:`start` upgrades its header.
        path: the rows' file, when it lives elsewhere than ``folder/episodes.partial.jsonl`` (e.g. beside
            committed benchmark results, so a run outlives its scratch folder); drawn frames stay in ``folder``.
    """

    def __init__(self, folder: str | Path, fingerprint: dict[str, Any], added: tuple[str, ...] | dict[str, Any] = (),
                 path: str | Path | None = None) -> None:
        self.folder = Path(folder)
        self.path = Path(path) if path is not None else self.folder / PARTIAL
        self.fingerprint = json.loads(json.dumps(fingerprint, sort_keys=True, default=str))
        self.added = dict(added) if isinstance(added, dict) else dict.fromkeys(added, ANY)

    def _same_run(self, old: Any) -> bool:
        if old == self.fingerprint:
            return True
        if not isinstance(old, dict):
            return False
        missing = [k for k in self.added if k not in old]
        if not missing or any(self.added[k] is not ANY and self.fingerprint.get(k) != self.added[k] for k in missing):
            return False
        if old != {k: v for k, v in self.fingerprint.items() if k not in missing}:
            return False
        log.info("%s predates the fingerprint keys %s; resuming it and adding them", self.path, ", ".join(missing))
        return True

    def load(self) -> list[dict[str, Any]]:
        """Rows of the episodes a previous run with the same settings finished (``[]`` if none)."""
        if not self.path.is_file():
            return []
        lines = self.path.read_text().splitlines()
        try:
            head = json.loads(lines[0]) if lines else {}
        except json.JSONDecodeError:
            head = {}
        if not self._same_run(head.get("fingerprint")):
            log.warning("%s was written with other settings; starting this run from episode 0", self.path)
            return []
        rows = []
        for line in lines[1:]:
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:  # the line a kill cut short; that episode runs again
                break
        return rows

    def start(self, rows: list[dict[str, Any]]) -> None:
        """Rewrite the file with the fingerprint and ``rows`` (drops a cut-short tail)."""
        self.folder.mkdir(parents=True, exist_ok=True)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(self.path) as tmp:
            lines = [json.dumps({"fingerprint": self.fingerprint})] + [json.dumps(r) for r in rows]
            tmp.write_text("\n".join(lines) + "\n")

    def append(self, row: dict[str, Any]) -> None:
        """Record one finished episode's row (flushed to disk before returning)."""
        with self.path.open("a") as fh:
            fh.write(json.dumps(row) + "\n")
            fh.flush()
            os.fsync(fh.fileno())

    def _strip_path(self, k: int) -> Path:
        return self.folder / f"strip_{k}.npz"

    def save_strip(self, k: int, episode: dict[str, Any]) -> None:
        """Keep the frames of drawn episode ``k`` (its ``frames``, ``goal_frame``, ``seed``, ``success``)."""
        arrays = {"frames": np.stack(episode["frames"]), "seed": np.int64(episode["seed"]),
                  "success": np.bool_(episode["success"])}
        if episode.get("goal_frame") is not None:
            arrays["goal_frame"] = np.asarray(episode["goal_frame"])
        with atomic_path(self._strip_path(k), suffix=".npz") as tmp:
            np.savez_compressed(tmp, **arrays)

    def strip(self, k: int) -> dict[str, Any] | None:
        """Drawn episode ``k`` as :meth:`save_strip` kept it, or ``None`` if it is missing or unreadable."""
        path = self._strip_path(k)
        if not path.is_file():
            return None
        try:
            with np.load(path) as z:
                return {"frames": list(z["frames"]), "seed": int(z["seed"]), "success": bool(z["success"]),
                        "goal_frame": z["goal_frame"] if "goal_frame" in z.files else None}
        except (OSError, ValueError, KeyError) as exc:
            log.warning("%s is unreadable (%s); episode %d is left out of the strip", path, exc, k)
            return None

    def clear(self) -> None:
        """Remove the partial files (after the run's outputs are written)."""
        self.path.unlink(missing_ok=True)
        for p in self.folder.glob("strip_*.npz"):
            p.unlink()
