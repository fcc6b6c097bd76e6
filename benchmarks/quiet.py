"""A guard around timed benchmark sections: wait (bounded) for a quiet machine, record the load.

Other processes on a small machine inflate absolute timings. Before a timed section the
guard polls the 1-minute load average until it falls below ``--quiet-load`` or
``--quiet-wait`` seconds have passed (0: no wait), then times the section anyway; the
columns it yields record the load, the machine (CPU model, cores, accelerator) and whether
the row was timed on a loaded machine (:data:`LOADED`).

Example::

    guard = QuietGuard.from_args(args)            # after add_quiet_args(parser)
    with guard.section(threads=1) as timing:
        ms = time_something()
    rows.append({"ms": ms, **stamp(seed), **timing})
"""

from __future__ import annotations

import argparse
import logging
import math
import time
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Callable, Iterator

from tcwm_gym.provenance import load_average, machine

__all__ = ["LOADED", "QuietGuard", "add_quiet_args", "is_loaded", "loaded_note"]

log = logging.getLogger(__name__)

LOADED = 1.5
"""1-min load average above which a row is marked ``loaded`` (its absolute times are inflated)."""


def is_loaded(load_start: float, load_end: float, threads: int = 1) -> bool:
    """Whether a section was timed on a loaded machine.

    The end load includes the section's own ``threads`` busy threads, so they are taken off it
    before it is compared; an unknown (NaN) load never marks a row.
    """
    return bool(load_start > LOADED or load_end - threads > LOADED)


@dataclass(frozen=True)
class QuietGuard:
    """How long to wait for a quiet machine before a timed section, and how load is read."""

    max_wait_s: float = 180.0
    """Longest wait per timed section in seconds (0: time at once)."""
    quiet_load: float = 1.0
    """1-min load average below which the machine counts as quiet."""
    poll_s: float = 5.0
    """Seconds between two load readings while waiting."""
    load: Callable[[], float] = load_average
    """Reads the 1-min load average (injected by tests)."""
    sleep: Callable[[float], None] = time.sleep
    """Waits between readings (injected by tests)."""
    clock: Callable[[], float] = time.monotonic
    """Monotonic seconds (injected by tests)."""

    def __post_init__(self) -> None:
        if self.max_wait_s < 0 or self.poll_s <= 0:
            raise ValueError(f"max_wait_s={self.max_wait_s} must be >= 0 and poll_s={self.poll_s} > 0")

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> "QuietGuard":
        """The guard the ``--quiet-wait`` / ``--quiet-load`` options of :func:`add_quiet_args` ask for."""
        return cls(max_wait_s=args.quiet_wait, quiet_load=args.quiet_load)

    def wait(self) -> tuple[float, float]:
        """Poll until the load is below ``quiet_load`` or ``max_wait_s`` has passed.

        Returns:
            ``(load, seconds waited)``: the last reading, which is above ``quiet_load`` when
            the wait gave up.
        """
        t0 = self.clock()
        load = self.load()
        if math.isnan(load) or load < self.quiet_load or self.max_wait_s == 0:
            return load, 0.0
        log.info("load average %.2f >= %.2f: waiting up to %.0f s before timing", load, self.quiet_load,
                 self.max_wait_s)
        while (left := self.max_wait_s - (self.clock() - t0)) > 0:
            self.sleep(min(self.poll_s, left))
            load = self.load()
            if load < self.quiet_load:
                return load, self.clock() - t0
        log.warning("load average still %.2f after %.0f s: timing anyway (the row is marked loaded when > %.1f)",
                    load, self.max_wait_s, LOADED)
        return load, self.clock() - t0

    @contextmanager
    def section(self, threads: int = 1) -> Iterator[dict[str, Any]]:
        """Wait for quiet, then time the ``with`` body; yields the row's timing columns.

        Args:
            threads: busy threads of the timed section itself (taken off the end load).

        Yields:
            ``load1`` (at the start of the section, after the wait), ``machine`` and
            ``quiet_wait_s`` at once; ``load1_end`` and ``loaded`` once the body has run.
        """
        load, waited = self.wait()
        columns: dict[str, Any] = {"load1": load, "machine": machine(), "quiet_wait_s": round(waited, 1)}
        yield columns
        end = self.load()
        columns.update(load1_end=end, loaded=is_loaded(load, end, threads))


def add_quiet_args(parser: argparse.ArgumentParser) -> None:
    """Add ``--quiet-wait`` and ``--quiet-load`` (read back by :meth:`QuietGuard.from_args`)."""
    default = QuietGuard()
    parser.add_argument("--quiet-wait", type=float, default=default.max_wait_s,
                        help="seconds to wait per timed section for the load to fall below --quiet-load (0: none)")
    parser.add_argument("--quiet-load", type=float, default=default.quiet_load,
                        help="1-min load average that counts as a quiet machine")


def loaded_note(rows: list[dict[str, Any]]) -> str:
    """The Markdown note on rows timed under load; ``""`` when no row carries ``loaded``."""
    marked = [r for r in rows if "loaded" in r]
    if not marked:
        return ""
    n = sum(bool(r["loaded"]) for r in marked)
    return (f"Timed sections waited (bounded by `--quiet-wait`) for a quiet machine; `load1` is the 1-min load "
            f"average when a section started, `load1_end` when it ended. `loaded` marks the rows timed at load > "
            f"{LOADED} ({n} of {len(marked)} here): their absolute times are inflated, ratios within a row less so.")
