"""Test-time visual perturbations of rendered frames (DINO-WM's protocol, as in the paper).

The paper (robustness experiment, claim C6) feeds each frozen world model input frames
corrupted by

* ``"noise"``: additive Gaussian pixel noise, ``sigma = 0.1`` on pixels in ``[0, 1]``;
* ``"jitter"``: colour jitter, a per-channel gain drawn from ``U[0.8, 1.2]`` and a per-channel
  offset from ``N(0, 0.05)``, one draw per frame;

both clipped back to ``[0, 1]`` and returned as uint8 frames, i.e. applied to the rendered
frames *before* the frozen encoder sees them. Every draw comes from the generator passed in,
so a seeded generator gives the same perturbed frames on every machine.

Example:
    >>> import numpy as np
    >>> frames = np.full((2, 8, 8, 3), 128, np.uint8)
    >>> noisy = perturb_frames(frames, "noise", np.random.default_rng(0))
    >>> noisy.dtype, noisy.shape, bool((noisy != frames).any())
    (dtype('uint8'), (2, 8, 8, 3), True)
    >>> bool((perturb_frames(frames, "none", np.random.default_rng(0)) == frames).all())
    True
"""

from __future__ import annotations

from typing import Literal, Sequence

import numpy as np

__all__ = ["PERTURBATIONS", "NOISE_SIGMA", "JITTER_GAIN", "JITTER_OFFSET_SIGMA", "Perturbation", "check_perturbation",
           "perturb_frames", "FramePerturber"]

Perturbation = Literal["none", "noise", "jitter"]
PERTURBATIONS = ("noise", "jitter")
"""The perturbations of the paper's robustness experiment (``"none"`` leaves frames alone)."""
NOISE_SIGMA = 0.1
"""Std of the Gaussian pixel noise, on pixels scaled to ``[0, 1]``."""
JITTER_GAIN = (0.8, 1.2)
"""Range of the uniform per-channel colour gain."""
JITTER_OFFSET_SIGMA = 0.05
"""Std of the Gaussian per-channel colour offset, on pixels scaled to ``[0, 1]``."""


def check_perturbation(kind: str | None) -> str:
    """``kind`` as one of ``"none"``, ``"noise"``, ``"jitter"`` (``None`` means ``"none"``).

    Raises:
        ValueError: any other name.
    """
    kind = "none" if kind is None else str(kind)
    if kind != "none" and kind not in PERTURBATIONS:
        raise ValueError(f"unknown perturbation {kind!r}; use one of {('none',) + PERTURBATIONS}")
    return kind


def perturb_frames(frames: np.ndarray, kind: str | None, rng: np.random.Generator) -> np.ndarray:
    """Perturbed copies of uint8 frames ``(..., H, W, 3)`` (``"none"``: an unchanged copy).

    Args:
        frames: uint8 RGB frames, one ``(H, W, 3)`` or a batch ``(B, H, W, 3)``.
        kind: ``"none"`` / ``None``, ``"noise"`` or ``"jitter"``.
        rng: the source of every random draw.

    Raises:
        ValueError: an unknown ``kind`` or frames that are not uint8 RGB.
    """
    kind = check_perturbation(kind)
    frames = np.asarray(frames)
    if frames.dtype != np.uint8 or frames.ndim < 3 or frames.shape[-1] != 3:
        raise ValueError(f"frames must be uint8 (..., H, W, 3), got {frames.dtype} {frames.shape}")
    if kind == "none":
        return frames.copy()
    x = frames.astype(np.float32) / 255.0
    if kind == "noise":
        x = x + rng.normal(0.0, NOISE_SIGMA, size=x.shape).astype(np.float32)
    else:  # one gain and offset per frame and channel, broadcast over its pixels
        shape = x.shape[:-3] + (1, 1, 3)
        gain = rng.uniform(*JITTER_GAIN, size=shape).astype(np.float32)
        offset = rng.normal(0.0, JITTER_OFFSET_SIGMA, size=shape).astype(np.float32)
        x = x * gain + offset
    return np.round(np.clip(x, 0.0, 1.0) * 255.0).astype(np.uint8)


class FramePerturber:
    """A perturbation with its own seeded stream, for frames that arrive one at a time (an env).

    Args:
        kind: ``"none"`` / ``None``, ``"noise"`` or ``"jitter"``.
        seed: seed of the stream (an int or a sequence of ints); :meth:`reseed` restarts it
            (e.g. at every episode reset).

    Example:
        >>> import numpy as np
        >>> p = FramePerturber("jitter", seed=3)
        >>> a = p(np.zeros((4, 4, 3), np.uint8)); p.reseed(3)
        >>> bool((p(np.zeros((4, 4, 3), np.uint8)) == a).all())
        True
    """

    def __init__(self, kind: str | None, seed: int | Sequence[int] = 0) -> None:
        self.kind = check_perturbation(kind)
        self.reseed(seed)

    @property
    def active(self) -> bool:
        """Whether frames are changed at all."""
        return self.kind != "none"

    def reseed(self, seed: int | Sequence[int]) -> None:
        """Restart the stream from ``seed``."""
        self._rng = np.random.default_rng(seed)

    def __call__(self, frames: np.ndarray) -> np.ndarray:
        """The perturbed frame(s); the input is returned untouched when the kind is ``"none"``."""
        return perturb_frames(frames, self.kind, self._rng) if self.active else frames
