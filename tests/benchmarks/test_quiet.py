"""Quiet-machine guard: bounded wait for a low load, load / machine / loaded columns per row."""

from __future__ import annotations

import argparse
import csv
import time

import pytest

from benchmarks import common
from benchmarks.quiet import LOADED, QuietGuard, add_quiet_args, is_loaded


def _readings(*values: float):
    """A load function that returns ``values`` in turn, then the last one for ever."""
    it = iter(values)
    last = [values[-1]]

    def load() -> float:
        last[0] = next(it, last[0])
        return last[0]

    return load


def _no_sleep(seconds: float) -> None:
    raise AssertionError(f"slept {seconds} s on a quiet machine")


def test_wait_returns_at_once_when_quiet():
    guard = QuietGuard(max_wait_s=60, load=lambda: 0.3, sleep=_no_sleep)
    t0 = time.perf_counter()
    assert guard.wait() == (0.3, 0.0)
    assert time.perf_counter() - t0 < 0.05


def test_wait_gives_up_after_the_bound_when_loaded():
    guard = QuietGuard(max_wait_s=0.1, poll_s=0.02, load=lambda: 3.0)
    t0 = time.perf_counter()
    load, waited = guard.wait()
    elapsed = time.perf_counter() - t0
    assert load == 3.0 and 0.1 <= waited <= elapsed < 0.5


def test_wait_stops_when_the_load_falls():
    slept: list[float] = []
    guard = QuietGuard(max_wait_s=60, poll_s=5, load=_readings(2.5, 2.0, 0.4), sleep=slept.append,
                       clock=lambda: 5.0 * len(slept))
    assert guard.wait() == (0.4, 10.0)
    assert slept == [5, 5]


def test_zero_wait_and_unknown_load_never_sleep():
    assert QuietGuard(max_wait_s=0, load=lambda: 4.0, sleep=_no_sleep).wait() == (4.0, 0.0)
    load, waited = QuietGuard(load=lambda: float("nan"), sleep=_no_sleep).wait()
    assert load != load and waited == 0.0
    with pytest.raises(ValueError, match="max_wait_s"):
        QuietGuard(max_wait_s=-1)


def test_loaded_takes_the_sections_own_threads_off_the_end_load():
    assert not is_loaded(0.5, 1.4) and not is_loaded(0.5, 3.0, threads=2)
    assert is_loaded(LOADED + 0.1, 0.0) and is_loaded(0.5, 2.6, threads=1)
    assert not is_loaded(float("nan"), float("nan"))


def test_section_rows_carry_load_machine_and_loaded():
    quiet = QuietGuard(load=_readings(0.2, 1.1), sleep=_no_sleep)
    with quiet.section(threads=1) as timing:
        assert set(timing) == {"load1", "machine", "quiet_wait_s"}
    assert timing["load1"] == 0.2 and timing["load1_end"] == 1.1 and timing["loaded"] is False
    assert "cores" in timing["machine"] and timing["quiet_wait_s"] == 0.0
    busy = QuietGuard(max_wait_s=0.05, poll_s=0.01, load=lambda: 2.4)
    with busy.section() as timing:
        pass
    assert timing["loaded"] is True and timing["load1"] == 2.4 and timing["quiet_wait_s"] >= 0.0


def test_options_build_the_guard():
    p = argparse.ArgumentParser()
    add_quiet_args(p)
    guard = QuietGuard.from_args(p.parse_args(["--quiet-wait", "0", "--quiet-load", "0.8"]))
    assert (guard.max_wait_s, guard.quiet_load) == (0.0, 0.8)
    assert QuietGuard.from_args(p.parse_args([])).max_wait_s == QuietGuard().max_wait_s > 0


def test_written_tables_mark_loaded_rows(tmp_path, monkeypatch):
    monkeypatch.setattr(common, "RESULTS", tmp_path)
    old = {"name": "old", "ms": 1.0, **common.stamp(0)}  # a kept row from before the guard
    rows = [old]
    for name, load in (("quiet", 0.3), ("busy", 2.2)):
        with QuietGuard(max_wait_s=0, load=lambda load=load: load).section() as timing:
            pass
        rows.append({"name": name, "ms": 2.0, **common.stamp(0), **timing})
    csv_path, md_path = common.write_results("demo", rows, "Demo", notes="First note.")
    got = list(csv.DictReader(csv_path.open()))
    assert [r["loaded"] for r in got] == ["", "False", "True"] and got[2]["load1"] == "2.2"
    md = md_path.read_text()
    assert "First note. Timed sections waited" in md and "(1 of 2 here)" in md and "| loaded |" in md
