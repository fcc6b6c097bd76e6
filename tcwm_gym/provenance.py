"""Where and how a result was produced: commit, date, machine and load, for headers and rows.

Checkpoint headers and benchmark rows carry these so a reader can judge a number without
the run that made it (a timing taken at load average 4 on 2 cores is not a quiet timing).
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
import subprocess
from pathlib import Path
from typing import Any

__all__ = ["git_commit", "machine", "load_average", "provenance"]

_ROOT = Path(__file__).resolve().parent.parent


def git_commit(root: str | Path = _ROOT) -> str:
    """Short commit of the source tree, ``+dirty`` when tracked files changed; ``unknown`` outside git."""
    try:
        sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True,
                             text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True).stdout.strip()
        return sha + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def machine() -> str:
    """CPU model, core count and accelerator, e.g. ``"Intel Xeon ... x2 cores, no GPU"``."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    gpu = "no GPU"
    try:
        import torch

        if torch.cuda.is_available():
            gpu = torch.cuda.get_device_name(0)
    except ImportError:
        pass
    return f"{cpu} x{os.cpu_count()} cores, {gpu}"


def load_average() -> float:
    """1-minute load average (NaN where the OS has none)."""
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return float("nan")


def provenance(**extra: Any) -> dict[str, Any]:
    """Commit, UTC date, machine, load average and torch threads, plus ``extra``."""
    import torch

    return {"commit": git_commit(), "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "machine": machine(), "load1": load_average(), "torch_threads": torch.get_num_threads(), **extra}
