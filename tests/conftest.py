"""Shared test fixtures, and the test session's own mesh cache.

Every test session meshes into a fresh temporary cache folder (``TACTILE_GRASP_CACHE_DIR``),
never the user's: a mesh another process cached there (fTetWild's output can differ from run to
run) must not change a test's outcome, and tests must not leave meshes behind. The folder is set
in the environment before any test runs, so the processes the tests spawn and the pytest-xdist
workers (started after ``pytest_configure``) inherit it and share it for the whole session.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

#: The variable ``tactile_core.meshing.mesh_cache_dir`` reads (spelled out here so that setting
#: it needs no library import before the session starts).
CACHE_ENV = "TACTILE_GRASP_CACHE_DIR"
#: Set beside it, so a nested pytest run (and an xdist worker) knows the folder is a test one.
SESSION_CACHE_ENV = "TACTILE_GRASP_TEST_SESSION_CACHE"

_CACHE_KEY = pytest.StashKey[str]()


def pytest_configure(config: pytest.Config) -> None:
    if hasattr(config, "workerinput"):
        return  # an xdist worker: its controller made the folder and exported it
    folder = tempfile.mkdtemp(prefix="tactile-grasp-test-cache-")
    config.stash[_CACHE_KEY] = folder
    os.environ[CACHE_ENV] = folder
    os.environ[SESSION_CACHE_ENV] = folder


def pytest_unconfigure(config: pytest.Config) -> None:
    folder = config.stash.get(_CACHE_KEY, None)
    if folder is not None:
        shutil.rmtree(folder, ignore_errors=True)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The modules that hold slow tests run first, each kept whole (its module fixtures are set
    up once). With CI's two workers the long tests then start early and the run ends on short
    ones: a long test started last would leave the other worker idle for its whole length."""
    slow_modules = {item.nodeid.split("::")[0] for item in items if item.get_closest_marker("slow")}
    items.sort(key=lambda item: item.nodeid.split("::")[0] not in slow_modules)  # stable


@pytest.fixture(scope="session")
def session_mesh_cache() -> Path:
    """The session's temporary mesh cache folder (the one ``mesh_cache_dir()`` returns)."""
    return Path(os.environ[SESSION_CACHE_ENV])


@pytest.fixture(scope="module")
def one_torch_thread() -> Iterator[None]:
    """Run a module's small-batch torch work on one thread, restored afterwards: on a shared
    2-core machine one thread is several times faster (no OpenMP spin-waiting)."""
    import torch

    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)
