"""tactile_core.base.atomic: the one atomic-write helper (temporary sibling, fsync, os.replace)."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tactile_core.base import atomic
from tactile_core.base.atomic import (
    atomic_path,
    atomic_write,
    atomic_write_bytes,
    atomic_write_text,
    temp_sibling,
)


class Boom(RuntimeError):
    pass


def _names(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir()}


def test_bytes_and_text_land_complete_with_no_temp_left(tmp_path: Path) -> None:
    target = tmp_path / "a.bin"
    atomic_write_bytes(target, b"old")
    assert atomic_write_bytes(target, b"\x00new\xff") == target
    assert target.read_bytes() == b"\x00new\xff"
    atomic_write_text(tmp_path / "b.json", json.dumps({"x": 1}))
    assert json.loads((tmp_path / "b.json").read_text()) == {"x": 1}
    assert _names(tmp_path) == {"a.bin", "b.json"}


def test_file_object_writers_numpy_and_csv(tmp_path: Path) -> None:
    target = tmp_path / "arrays.npz"
    with atomic_write(target) as fh:  # np.savez given a file object adds no ".npz"
        np.savez(fh, a=np.arange(5), b=np.eye(2))
    with np.load(target) as data:
        assert np.array_equal(data["a"], np.arange(5)) and np.array_equal(data["b"], np.eye(2))
    with atomic_write(tmp_path / "log.csv", "w", newline="") as fh:
        csv.writer(fh).writerows([["step", "x"], [1, "a,b"]])
    with open(tmp_path / "log.csv", newline="") as fh:
        assert list(csv.reader(fh)) == [["step", "x"], ["1", "a,b"]]
    assert _names(tmp_path) == {"arrays.npz", "log.csv"}


@pytest.mark.parametrize("existed", [True, False])
def test_exception_mid_write_keeps_the_old_file_and_removes_the_temp(
    tmp_path: Path, existed: bool
) -> None:
    target = tmp_path / "ckpt.pt"
    if existed:
        target.write_bytes(b"old content")
    with pytest.raises(Boom), atomic_write(target) as fh:
        fh.write(b"half of the new")
        fh.flush()
        assert temp_sibling(target).read_bytes() == b"half of the new"  # written aside
        assert not existed or target.read_bytes() == b"old content"  # not yet in place
        raise Boom
    if existed:
        assert target.read_bytes() == b"old content"
        assert _names(tmp_path) == {"ckpt.pt"}
    else:
        assert _names(tmp_path) == set()


def test_a_failed_commit_keeps_the_old_file(tmp_path: Path, monkeypatch: Any) -> None:
    target = tmp_path / "x.json"
    target.write_text("old")

    def failing_replace(src: Any, dst: Any) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(OSError, match="disk full"):
        atomic_write_text(target, "new")
    assert target.read_text() == "old"
    assert _names(tmp_path) == {"x.json"}


def test_the_temp_is_fsynced_before_the_one_replace(tmp_path: Path, monkeypatch: Any) -> None:
    events: list[tuple[str, Any]] = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd: int) -> None:
        events.append(("fsync", os.fstat(fd).st_ino))
        real_fsync(fd)

    def replace(src: Any, dst: Any) -> None:
        events.append(("replace", (str(src), str(dst))))
        real_replace(src, dst)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    target = tmp_path / "f.bin"
    atomic_write_bytes(target, b"data")
    tmp = str(temp_sibling(target))
    replaces = [e for e in events if e[0] == "replace"]
    assert replaces == [("replace", (tmp, str(target)))]
    # A rename keeps the inode: the file fsync'ed is the one that became the target.
    assert events.index(("fsync", target.stat().st_ino)) < events.index(replaces[0])


def test_atomic_path_for_writers_that_open_the_path_themselves(tmp_path: Path) -> None:
    target = tmp_path / "mesh.npz"
    target.write_bytes(b"old")
    with atomic_path(target) as tmp:
        assert tmp.parent == tmp_path and tmp != target
        with open(tmp, "wb") as fh:
            np.savez(fh, v=np.ones(3))
    with np.load(target) as data:
        assert np.array_equal(data["v"], np.ones(3))
    assert _names(tmp_path) == {"mesh.npz"}


def test_atomic_path_refuses_a_writer_that_wrote_elsewhere(tmp_path: Path) -> None:
    target = tmp_path / "m.npz"
    target.write_bytes(b"old")
    # A stale temp from a crashed write must not be published in place of ours.
    temp_sibling(target).write_bytes(b"stale")
    with pytest.raises(FileNotFoundError, match="did not create"), atomic_path(target) as tmp:
        np.savez(str(tmp), v=np.ones(1))  # np.savez appends ".npz" to this name
    assert target.read_bytes() == b"old"
    assert not temp_sibling(target).exists()


def test_overwrite_false_keeps_the_first_writer(tmp_path: Path) -> None:
    target = tmp_path / "cache.npz"
    atomic_write_bytes(target, b"first", unique=True, overwrite=False)
    atomic_write_bytes(target, b"second", unique=True, overwrite=False)
    assert target.read_bytes() == b"first"
    assert _names(tmp_path) == {"cache.npz"}


def test_unique_temps_let_two_writers_overlap(tmp_path: Path) -> None:
    target = tmp_path / "jobs.json"
    with atomic_write(target, "w", unique=True) as a, atomic_write(target, "w", unique=True) as b:
        assert a.name != b.name
        a.write("from a")
        b.write("from b")
    assert target.read_text() == "from a"  # a's block ends last (contexts unwind inner first)
    assert _names(tmp_path) == {"jobs.json"}


def test_bad_mode_names_the_field_and_the_valid_choices(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"mode='a'.*\['w', 'wb'\]"):
        with atomic_write(tmp_path / "x", "a"):
            pass
    assert atomic.WRITE_MODES == ("w", "wb")
    assert _names(tmp_path) == set()
