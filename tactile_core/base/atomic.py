"""Atomic file writes: a temporary sibling, fsync, then one rename into place.

A reader (or a process resumed after ``kill -9`` or a power loss) sees either the old file or
the complete new one, never a torn one. Every writer of the library goes through here:
checkpoints, replay buffers, log rewrites, sweep results and the mesh cache.

* :func:`atomic_write` yields an open file object (``torch.save``, ``np.savez``, ``json.dump``
  and ``csv`` writers all take one; ``np.savez`` given a *path* would append ``.npz``);
* :func:`atomic_path` yields the temporary path, for writers that insist on opening it;
* :func:`atomic_write_bytes` / :func:`atomic_write_text` for data already in memory.

The temporary sibling is ``<name>.tmp`` by default: deterministic, so a write cut short by a
crash is overwritten by the next write of the same file, and leftovers can be found with a
glob. ``unique=True`` gives each write its own hidden ``.<name>.<pid>-<random>.tmp``, for paths
that several processes may write at once. ``overwrite=False`` publishes only if the path does
not exist yet (a hard link: the first writer wins and later ones are silently discarded), for
caches whose racing writers must all end up reading the same file.

The parent folder must exist; it is not created here (a typo in a path should fail).
"""

from __future__ import annotations

import os
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

__all__ = [
    "WRITE_MODES",
    "atomic_path",
    "atomic_write",
    "atomic_write_bytes",
    "atomic_write_text",
    "temp_sibling",
]

#: The ``mode`` values :func:`atomic_write` accepts (text and binary; always a whole new file).
WRITE_MODES = ("w", "wb")


def temp_sibling(path: str | os.PathLike[str], unique: bool = False) -> Path:
    """The temporary file a write of ``path`` goes through (see the module docstring)."""
    path = Path(path)
    if unique:
        return path.with_name(f".{path.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp")
    return path.with_name(path.name + ".tmp")


@contextmanager
def atomic_path(
    path: str | os.PathLike[str], *, unique: bool = False, overwrite: bool = True
) -> Iterator[Path]:
    """Yield a temporary sibling path for the caller to write; on success it is fsync'ed and
    moved onto ``path``. On an exception it is removed and ``path`` is left as it was.

    The writer must create exactly the path it is given (FileNotFoundError otherwise, rather
    than publishing nothing or a stale file).
    """
    path = Path(path)
    tmp = temp_sibling(path, unique)
    with _committing(tmp, path, overwrite):
        tmp.unlink(missing_ok=True)  # a crashed write's leftover must not pass for ours
        yield tmp
        if not tmp.is_file():
            raise FileNotFoundError(
                f"the writer did not create {tmp} (it must write exactly the path it is given)"
            )
        with open(tmp, "rb+") as fh:  # rb+: fsync needs a writable descriptor on some systems
            os.fsync(fh.fileno())


@contextmanager
def atomic_write(
    path: str | os.PathLike[str],
    mode: str = "wb",
    *,
    unique: bool = False,
    overwrite: bool = True,
    encoding: str | None = None,
    newline: str | None = None,
) -> Iterator[IO[Any]]:
    """Yield a file object open on a temporary sibling of ``path``; when the block ends
    without an exception it is flushed, fsync'ed and renamed onto ``path``. On an exception
    the temporary file is removed and ``path`` keeps its old content (or stays absent).

    ``mode`` is one of :data:`WRITE_MODES`; ``encoding`` and ``newline`` are ``open``'s (text
    mode only).
    """
    if mode not in WRITE_MODES:
        raise ValueError(f"mode={mode!r} is not an atomic write mode; valid: {list(WRITE_MODES)}")
    path = Path(path)
    tmp = temp_sibling(path, unique)
    with _committing(tmp, path, overwrite):
        with open(tmp, mode, encoding=encoding, newline=newline) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())


def atomic_write_bytes(
    path: str | os.PathLike[str], data: bytes, *, unique: bool = False, overwrite: bool = True
) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    with atomic_write(path, "wb", unique=unique, overwrite=overwrite) as fh:
        fh.write(data)
    return Path(path)


def atomic_write_text(
    path: str | os.PathLike[str],
    text: str,
    *,
    encoding: str | None = None,
    newline: str | None = None,
    unique: bool = False,
    overwrite: bool = True,
) -> Path:
    """Write ``text`` to ``path`` atomically; returns the path."""
    with atomic_write(
        path, "w", encoding=encoding, newline=newline, unique=unique, overwrite=overwrite
    ) as fh:
        fh.write(text)
    return Path(path)


@contextmanager
def _committing(tmp: Path, path: Path, overwrite: bool) -> Iterator[None]:
    """Publish ``tmp`` as ``path`` when the block succeeds; remove ``tmp`` in every case."""
    try:
        yield
        if overwrite:
            # Looked up at call time (not imported by name): tests patch os.replace to kill a
            # process at a commit point.
            os.replace(tmp, path)
        else:
            try:
                os.link(tmp, path)  # atomic, and fails if the file exists: the first one wins
            except FileExistsError:
                pass
            except OSError:  # no hard links on this file system: a rename, which can race
                if not path.exists():
                    os.replace(tmp, path)
        _fsync_dir(path.parent)
    finally:
        tmp.unlink(missing_ok=True)


def _fsync_dir(folder: Path) -> None:
    # The rename itself reaches the disk only with its directory's entry; best effort, since
    # some systems (Windows, some network file systems) cannot open or sync a directory.
    if os.name != "posix":
        return
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
