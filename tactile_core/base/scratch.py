"""A process's scratch folders: temporary files an engine or a loader needs on disk for as long
as the process runs (PyBullet reads soft bodies from ``.vtk`` files, a mesh turned to its rest
pose is loaded from a file), removed when the interpreter exits.

One folder per prefix and process. A forked child makes its own on first use, and only the
process that made a folder removes it, so a child's exit never pulls files from under its
parent. A process killed outright (SIGKILL) leaves its folder behind in the system's temp dir.
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path

_FOLDERS: dict[tuple[int, str], Path] = {}


def scratch_dir(prefix: str) -> Path:
    """This process's scratch folder for ``prefix`` (made on first use, or again if it was
    deleted meanwhile), removed at interpreter exit."""
    key = (os.getpid(), prefix)
    folder = _FOLDERS.get(key)
    if folder is None or not folder.is_dir():
        folder = Path(tempfile.mkdtemp(prefix=prefix))
        _FOLDERS[key] = folder
        atexit.register(_remove, folder, os.getpid())
    return folder


def _remove(folder: Path, owner_pid: int) -> None:
    if os.getpid() == owner_pid:
        shutil.rmtree(folder, ignore_errors=True)
