"""exprgen.caches: what a cache file holds is whole, whoever else writes it at the same time."""

import multiprocessing

import numpy as np
import pytest

from exprgen.caches import save_npz


def _write_repeatedly(path, value, times):
    for _ in range(times):
        save_npz(path, key=f"writer {value}", values=np.full(10_000, value))


def test_two_processes_filling_one_cache_both_succeed(tmp_path):
    path = tmp_path / "faces.npz"
    context = multiprocessing.get_context("fork")
    writers = [context.Process(target=_write_repeatedly, args=(path, value, 40)) for value in (1, 2)]
    for writer in writers:
        writer.start()
    for writer in writers:
        writer.join(timeout=60)
    assert [writer.exitcode for writer in writers] == [0, 0]
    with np.load(path) as cached:
        value = int(cached["values"][0])
        assert str(cached["key"]) == f"writer {value}" and (cached["values"] == value).all()
    assert [p.name for p in tmp_path.iterdir()] == ["faces.npz"]


class Unwritable:
    def __array__(self, dtype=None, copy=None):
        raise RuntimeError("disk full")


def test_a_failed_write_keeps_the_old_cache_and_leaves_nothing_behind(tmp_path):
    path = tmp_path / "nested" / "points.npz"
    save_npz(path, key="old", points=np.arange(3))
    with pytest.raises(RuntimeError, match="disk full"):
        save_npz(path, key="new", points=Unwritable())
    with np.load(path) as cached:
        assert str(cached["key"]) == "old" and cached["points"].tolist() == [0, 1, 2]
    assert [p.name for p in path.parent.iterdir()] == ["points.npz"]
