"""Episode-level train/validation split."""

import numpy as np
import pytest

from tcwm_gym.data import episode_split


def test_split_is_disjoint_complete_and_seeded():
    tr, va = episode_split(10, 0.2, seed=3)
    assert len(va) == 2 and len(tr) == 8
    assert set(tr).isdisjoint(va) and set(tr) | set(va) == set(range(10))
    tr2, va2 = episode_split(10, 0.2, seed=3)
    np.testing.assert_array_equal(va, va2)
    assert any(not np.array_equal(episode_split(10, 0.2, seed=s)[1], va) for s in range(4, 8))


def test_split_keeps_one_validation_episode_and_rejects_bad_fraction():
    assert len(episode_split(2, 0.01, seed=0)[1]) == 1
    with pytest.raises(ValueError, match="val_fraction"):
        episode_split(5, 1.0, seed=0)
