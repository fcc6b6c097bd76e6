"""Exceptions with one-line messages that name the fix."""

from __future__ import annotations

__all__ = ["TCWMError", "DatasetError", "CheckpointError", "WeightsNotFoundError"]


class TCWMError(Exception):
    """Base class of every error the package raises on bad input."""


class DatasetError(TCWMError):
    """A dataset file is missing, truncated, corrupt or of a foreign format."""


class CheckpointError(TCWMError):
    """A checkpoint is missing, truncated, foreign or incompatible."""


class WeightsNotFoundError(TCWMError, FileNotFoundError):
    """Pretrained encoder weights are not available on this machine."""
