"""The demo as a benchmark row: ``tcwm demo`` from scratch, its duration and its goal-reaching success.

Usage::

    python -m benchmarks.demo [--out runs/bench-demo] [--seed 0]

Runs ``tcwm demo`` with its defaults into a fresh folder (an existing, finished folder is only
recorded, never re-timed), then keeps one row under ``results/demo_runs/`` with the time of
every stage, the total, CEM's and random actions' success with their 95 % Wilson intervals,
the held-out model metrics and the load average at the start and end, and writes
``results/demo.{csv,md}``. A row whose load average exceeded 1.5 is marked ``loaded``: its
times are inflated by other processes on the machine.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from benchmarks.common import keep_row, kept_rows, stamp, write_results
from tcwm_gym.provenance import load_average


def row_from(result: dict[str, Any], seed: int) -> dict[str, Any]:
    """One table row from a ``demo_result.json``."""
    cem, rnd, held = result["cem"], result["random"], result["heldout"]
    times = result["times_s"]
    load_start = result.get("provenance", {}).get("load1_start", float("nan"))
    load_end = result.get("load1_end", float("nan"))
    return {"task": "wall", "protocol": cem["protocol"], "cem_successes": cem["successes"],
            "random_successes": rnd["successes"], "episodes": cem["episodes"],
            "cem_success": cem["success_rate"], "cem_ci95": "[{:.2f}, {:.2f}]".format(*cem["success_ci95"]),
            "random_success": rnd["success_rate"], "random_ci95": "[{:.2f}, {:.2f}]".format(*rnd["success_ci95"]),
            "max_steps": cem["settings"]["max_steps"], "horizon": cem["settings"]["horizon"],
            "nmse_h1": held["latent_nmse_h1"], "nmse_h5": held["latent_nmse_h5"],
            "r2_h1": held["state_r2_proprio_h1"], "zs_dims": len(result["task_dims"]),
            **{f"{k}_s": round(v, 1) for k, v in times.items()}, "total_s": round(sum(times.values()), 1),
            "time_per_plan_s": cem["time_per_plan_s"], "load1_start": load_start, "load1_end": load_end,
            # Unknown load (a result written before the demo recorded it) is not claimed quiet.
            "loaded": bool(max(load_start, load_end) > 1.5) if math.isfinite(load_start + load_end) else None,
            **stamp(seed, **{k: v for k, v in result.get("settings", {}).items() if k != "seed"})}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="runs/bench-demo", help="demo folder (fresh: the demo runs; finished: recorded)")
    p.add_argument("--seed", type=int, default=0, help="demo seed")
    args = p.parse_args()
    out = Path(args.out)
    result_path = out / "demo_result.json"
    if not result_path.exists():
        from tcwm_gym.cli import main as tcwm

        if tcwm(["demo", "--out", str(out), "--seed", str(args.seed)]) != 0:
            raise SystemExit("tcwm demo failed")
        result = json.loads(result_path.read_text())
        result["load1_end"] = load_average()
        result_path.write_text(json.dumps(result, indent=2))
    result = json.loads(result_path.read_text())
    keep_row("demo", f"{out.name}-s{args.seed}", row_from(result, args.seed))
    rows = kept_rows("demo")
    write_results("demo", rows, "tcwm demo: duration and goal reaching (Wall, strict protocol, goal in the other room)",
                  notes="Times in seconds per stage on this machine, 1 torch thread; loaded = load average > 1.5 "
                        "at start or end (times inflated). Success over the demo's episodes (seeds 99+) with "
                        "95 % Wilson intervals.")


if __name__ == "__main__":
    main()
