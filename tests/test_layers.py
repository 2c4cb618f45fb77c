"""The layer contract (``lint-imports``, configured in pyproject.toml): it holds on the code,
and it fails on an upward import, also one made inside a function, but not on one inside an
``if TYPE_CHECKING:`` block. The planted imports go into a copy of the packages."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("tactile_registry", "tactile_core", "backends", "agents", "encoders", "benchmarks")
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")

pytestmark = pytest.mark.skipif(
    not LINT_IMPORTS.is_file(), reason="lint-imports not installed (the dev extra)"
)


def _lint(root: Path) -> subprocess.CompletedProcess[str]:
    # The packages under root come first on the path, before the installed checkout.
    env = {**os.environ, "PYTHONPATH": str(root)}
    return subprocess.run(
        [str(LINT_IMPORTS), "--no-cache", str(root / "pyproject.toml")],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.fixture(scope="module")
def copy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("layers")
    for package in PACKAGES:
        shutil.copytree(
            REPO_ROOT / package, root / package, ignore=shutil.ignore_patterns("__pycache__")
        )
    shutil.copy(REPO_ROOT / "pyproject.toml", root / "pyproject.toml")
    return root


def test_the_contracts_hold() -> None:
    proc = _lint(REPO_ROOT)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    assert "0 broken" in proc.stdout


def _plant(copy: Path, module: str, code: str) -> str:
    file = copy / module
    original = file.read_text()
    file.write_text(original + "\n" + code)
    try:
        proc = _lint(copy)
    finally:
        file.write_text(original)
    assert proc.stderr == "" or "Traceback" not in proc.stderr, proc.stderr
    return proc.stdout if proc.returncode else ""


def test_an_upward_import_inside_a_function_breaks_the_layers(copy: Path) -> None:
    out = _plant(
        copy,
        "tactile_core/specs.py",
        "def _planted():\n    import tactile_core.envs.grasp_env  # noqa\n",
    )
    assert "tactile_core.specs is not allowed to import tactile_core.envs" in out


def test_an_engine_import_in_the_encoders_breaks_a_contract(copy: Path) -> None:
    out = _plant(copy, "encoders/cnn.py", "from tactile_core import specs  # noqa\n")
    assert "encoders.cnn -> tactile_core" in out


def test_type_checking_imports_are_left_out(copy: Path) -> None:
    code = (
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    import tactile_core.envs.grasp_env\n"
    )
    assert _plant(copy, "tactile_core/specs.py", code) == ""
