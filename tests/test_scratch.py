"""Scratch folders (``tactile_core.base.scratch``) go when their process ends, and only then:
PyBullet's ``.vtk`` files and turned rest-pose meshes used to pile up in /tmp, one folder per
process that ever built an env."""

from __future__ import annotations

import atexit
import os
import subprocess
import sys
from pathlib import Path

from tactile_core.base.scratch import scratch_dir


def _run(code: str) -> list[str]:
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300
    )
    return out.stdout.split()


def test_a_process_scratch_folder_is_removed_when_it_exits() -> None:
    code = (
        "from tactile_core.base.scratch import scratch_dir\n"
        "d = scratch_dir('tactile_test_scratch_')\n"
        "(d / 'f.txt').write_text('x')\n"
        "assert scratch_dir('tactile_test_scratch_') == d\n"  # one folder per prefix
        "print(d)\n"
    )
    (folder,) = _run(code)
    assert Path(folder).name.startswith("tactile_test_scratch_")
    assert not Path(folder).exists()


def test_a_forked_child_gets_its_own_folder_and_leaves_the_parents() -> None:
    """The child inherits the parent's exit handlers: running them at its exit removes its own
    folder and must leave the parent's."""
    parent = scratch_dir("tactile_test_fork_")
    (parent / "kept.txt").write_text("x")
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns into pytest
        try:
            os.close(read)
            own = scratch_dir("tactile_test_fork_")
            atexit._run_exitfuncs()  # what a normal interpreter exit runs
            os.write(write, f"{own} {int(own.exists())}".encode())
        finally:
            os._exit(0)
    os.close(write)
    child_folder, child_left = os.read(read, 4096).decode().split()
    os.close(read)
    os.waitpid(pid, 0)
    assert Path(child_folder) != parent
    assert child_left == "0"  # the child's own folder went at its exit
    assert (parent / "kept.txt").is_file()


def test_pybullet_soft_body_files_go_with_their_process() -> None:
    code = (
        "from backends.pybullet.softbody import mesh_and_vtk\n"
        "from tactile_core.scene.catalogue import get_object\n"
        "_, path = mesh_and_vtk(get_object('box'))\n"
        "assert path.is_file()\n"
        "print(path)\n"
    )
    (path,) = _run(code)
    assert not Path(path).exists()
    assert not Path(path).parent.exists()
