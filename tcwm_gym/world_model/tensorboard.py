"""``tcwm train --tensorboard DIR``: the rows of ``log.csv`` as TensorBoard scalars.

Every training row (each loss term and the learning rate) becomes ``train/<name>`` and
every validation row (the loss terms and ``nmse_h1``) ``val/<name>``, at the optimiser step.
TensorBoard is optional (``pip install 'tcwm-gym[tensorboard]'``); ``log.csv`` is written
either way.
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path
from typing import Any

__all__ = ["TENSORBOARD_HINT", "require_tensorboard", "ScalarLog"]

TENSORBOARD_HINT = "pip install 'tcwm-gym[tensorboard]'"

_NOT_SCALARS = ("split", "step", "passes", "minutes")
"""Row columns that say where a row is rather than what was measured."""


def require_tensorboard() -> None:
    """Check that the tensorboard package is importable.

    Raises:
        ImportError: it is not (one line naming the install command).
    """
    if importlib.util.find_spec("tensorboard") is None:
        raise ImportError(f"--tensorboard needs the tensorboard package: run `{TENSORBOARD_HINT}`")


class ScalarLog:
    """Writes log rows as scalars to a TensorBoard folder; does nothing without one.

    Args:
        log_dir: event-file folder, or ``None`` for a log that writes nothing (other ranks,
            runs without ``--tensorboard``).
        start_step: the step a resumed run continues from: events an interrupted segment
            wrote after it are dropped, so the curves do not fold back on themselves.
    """

    def __init__(self, log_dir: str | Path | None, start_step: int = 0) -> None:
        self.writer = None
        if log_dir is not None:
            require_tensorboard()
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(str(log_dir), purge_step=start_step + 1 if start_step else None)

    def add(self, row: dict[str, Any]) -> None:
        """Write the finite numbers of one ``log.csv`` row as ``<split>/<name>`` at ``row["step"]``."""
        if self.writer is None:
            return
        for name, value in row.items():
            if name in _NOT_SCALARS or isinstance(value, bool) or not isinstance(value, (int, float)):
                continue
            if math.isfinite(value):
                self.writer.add_scalar(f"{row['split']}/{name}", value, int(row["step"]))

    def close(self) -> None:
        """Flush and close the event file."""
        if self.writer is not None:
            self.writer.close()
            self.writer = None
