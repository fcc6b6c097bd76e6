"""Atomic writes: the target appears whole or not at all."""

from __future__ import annotations

import pytest

from tcwm_gym.atomic import atomic_path, exclusive_lock, write_text_atomic


def test_write_replaces_whole_file_and_leaves_no_temp(tmp_path):
    p = tmp_path / "sub" / "a.json"
    write_text_atomic(p, "one")
    write_text_atomic(p, "two")
    assert p.read_text() == "two" and sorted(x.name for x in p.parent.iterdir()) == ["a.json"]


def test_failed_write_keeps_the_old_file(tmp_path):
    p = tmp_path / "a.txt"
    p.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_path(p, suffix=".txt") as tmp:
            assert tmp.suffix == ".txt"
            tmp.write_text("half")
            raise RuntimeError("interrupted")
    assert p.read_text() == "old" and [x.name for x in tmp_path.iterdir()] == ["a.txt"]


def test_exclusive_lock_tells_the_second_holder_the_work_is_taken(tmp_path):
    with exclusive_lock(tmp_path / "run") as first:
        assert first is True
        # a second open file description conflicts as a second process would
        with exclusive_lock(tmp_path / "run") as second:
            assert second is False
        with exclusive_lock(tmp_path / "other") as elsewhere:
            assert elsewhere is True
    with exclusive_lock(tmp_path / "run") as again:  # released when the block ends
        assert again is True


def test_exclusive_lock_is_released_when_the_block_raises(tmp_path):
    with pytest.raises(RuntimeError):
        with exclusive_lock(tmp_path, wait=True):
            raise RuntimeError("boom")
    with exclusive_lock(tmp_path) as mine:
        assert mine is True
