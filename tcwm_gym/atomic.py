"""Atomic file writes (write to a temporary name beside the target, then rename) and
exclusive locks on work folders.

Readers never see a half-written checkpoint, table or figure, and an interrupted write
leaves the previous file in place. (Datasets and token caches use their own resumable
``.partial`` files instead; see :mod:`tcwm_gym.data.format`.)
"""

from __future__ import annotations

import fcntl
import os
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

__all__ = ["atomic_path", "write_text_atomic", "write_bytes_atomic", "exclusive_lock"]


@contextmanager
def atomic_path(path: str | Path, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path to write to; it replaces ``path`` when the block succeeds.

    Args:
        path: the final file.
        suffix: appended to the temporary name, for writers that infer the format from it
            (e.g. ``".png"`` for matplotlib, ``".zip"`` for SB3).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.tmp{os.getpid()}{suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


@contextmanager
def exclusive_lock(folder: str | Path, wait: bool = False) -> Iterator[bool]:
    """Hold an exclusive lock on ``folder`` (its ``.lock`` file) for the block.

    Two processes resuming the same run would overwrite each other's checkpoints; with this
    lock the second one learns that the work is taken. The kernel drops the lock when its
    process dies (even by ``kill -9``), so a crash leaves no stale lock behind.

    Args:
        folder: the work folder (created if missing).
        wait: block until the lock is free instead of giving up at once.

    Yields:
        True when this process holds the lock; False (only with ``wait=False``) when another does.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / ".lock", "a") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            yield False
            return
        try:
            yield True
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
