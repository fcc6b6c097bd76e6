"""Test-time perturbations: the paper's noise and colour-jitter statistics, seeding, errors."""

from __future__ import annotations

import numpy as np
import pytest

from tcwm_gym.evaluation import perturb
from tcwm_gym.evaluation.perturb import FramePerturber, check_perturbation, perturb_frames


def test_noise_has_sigma_one_tenth_of_the_pixel_range():
    frames = np.full((4, 32, 32, 3), 128, np.uint8)  # mid-grey: no clipping
    out = perturb_frames(frames, "noise", np.random.default_rng(0))
    delta = (out.astype(float) - frames) / 255.0
    assert abs(delta.mean()) < 0.005 and delta.std() == pytest.approx(perturb.NOISE_SIGMA, rel=0.05)
    clipped = perturb_frames(np.full((1, 32, 32, 3), 255, np.uint8), "noise", np.random.default_rng(0))
    assert clipped.max() == 255 and clipped.min() < 255 and clipped.dtype == np.uint8


def test_jitter_is_one_gain_and_offset_per_frame_and_channel():
    rng = np.random.default_rng(1)
    frames = rng.integers(40, 200, (50, 8, 8, 3), dtype=np.uint8)
    out = perturb_frames(frames, "jitter", np.random.default_rng(2)).astype(float) / 255.0
    x = frames.astype(float) / 255.0
    gains = []
    for f in range(len(frames)):
        for c in range(3):  # an affine map per (frame, channel): fit it back
            g, o = np.polyfit(x[f, ..., c].ravel(), out[f, ..., c].ravel(), 1)
            gains.append(g)
            assert abs(o) < 0.2
    gains = np.asarray(gains)
    lo, hi = perturb.JITTER_GAIN
    assert lo - 0.02 <= gains.min() and gains.max() <= hi + 0.02 and gains.std() > 0.05


def test_seeded_streams_repeat_and_none_is_a_copy():
    frames = np.random.default_rng(3).integers(0, 256, (2, 8, 8, 3), dtype=np.uint8)
    for kind in ("noise", "jitter"):
        a = perturb_frames(frames, kind, np.random.default_rng(7))
        assert np.array_equal(a, perturb_frames(frames, kind, np.random.default_rng(7)))
        assert not np.array_equal(a, perturb_frames(frames, kind, np.random.default_rng(8)))
        assert not np.array_equal(a, frames)
    same = perturb_frames(frames, None, np.random.default_rng(0))
    assert np.array_equal(same, frames) and same is not frames
    p = FramePerturber("noise", seed=5)
    first = p(frames[0])
    assert not np.array_equal(p(frames[0]), first)  # the stream moves on
    p.reseed(5)
    assert np.array_equal(p(frames[0]), first) and first.shape == (8, 8, 3)
    off = FramePerturber(None)
    assert not off.active and off(frames) is frames


def test_bad_inputs_raise_one_line_errors():
    with pytest.raises(ValueError, match="unknown perturbation 'blur'") as err:
        check_perturbation("blur")
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="uint8"):
        perturb_frames(np.zeros((2, 4, 4, 3), np.float32), "noise", np.random.default_rng(0))
    assert check_perturbation(None) == "none" and check_perturbation("jitter") == "jitter"
