"""The test tiers and their plumbing: the session's own mesh cache, the CI script's order and
command, the set-up script keeping a working environment, the nightly tier's report."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

from benchmarks import nightly
from tactile_core.meshing import mesh_cache_dir

REPO = Path(__file__).resolve().parents[1]


def test_the_session_meshes_into_its_own_temporary_cache(session_mesh_cache: Path) -> None:
    """Not the user's cache (``~/.cache/tactile-grasp`` or one they set): a fresh temporary
    folder, the same in the processes the tests start."""
    assert mesh_cache_dir() == session_mesh_cache
    assert session_mesh_cache.is_relative_to(Path(tempfile.gettempdir()))
    assert session_mesh_cache.name.startswith("tactile-grasp-test-cache-")
    default = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    assert not session_mesh_cache.is_relative_to(default)
    child = subprocess.run(
        [sys.executable, "-c", "from tactile_core.meshing import mesh_cache_dir as d; print(d())"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    assert Path(child) == session_mesh_cache


def test_ci_runs_the_readme_test_command_after_lint_and_types() -> None:
    readme = (REPO / "README.md").read_text()
    command = "bash .ci/setup && .venv/bin/python -m pytest -q -n 2"  # as README.md writes it
    assert command in readme
    lines = [ln.strip() for ln in (REPO / ".ci" / "run").read_text().splitlines()]
    (tests,) = [i for i, ln in enumerate(lines) if ln.startswith(command)]
    assert '-m "not nightly"' in lines[tests] and "-n 2" in lines[tests]  # slow ones too
    first = {
        tool: min(i for i, ln in enumerate(lines) if ln.startswith(f"$py -m {tool}"))
        for tool in ("ruff", "mypy")
    }
    smoke = min(i for i, ln in enumerate(lines) if "benchmarks.grasp --preset smoke" in ln)
    assert max(first.values()) < tests < smoke
    assert not any("plugin_pkg" in ln for ln in (REPO / ".ci" / "setup").read_text().splitlines())


def _fake_python(bin_dir: Path, log: Path) -> None:
    """A ``python3`` that logs its arguments and answers only what .ci/setup asks of it."""
    bin_dir.mkdir()
    script = bin_dir / "python3"
    script.write_text(
        "#!/bin/sh\n"
        f'echo "$@" >> "{log}"\n'
        'if [ "$1" = "-VV" ]; then echo "Python 3.11.2 (fake)"; fi\n'
        'if [ "$1" = "-m" ] && [ "$2" = "venv" ]; then exit 3; fi\n'  # stop before any pip
        "exit 0\n"
    )
    script.chmod(0o755)


def test_setup_keeps_a_working_environment_and_rebuilds_a_stale_one(tmp_path: Path) -> None:
    (tmp_path / ".ci").mkdir()
    (tmp_path / ".ci" / "setup").write_text((REPO / ".ci" / "setup").read_text())
    (tmp_path / "pyproject.toml").write_text((REPO / "pyproject.toml").read_text())
    log = tmp_path / "python3.log"
    _fake_python(tmp_path / "bin", log)
    venv_bin = tmp_path / ".venv" / "bin"
    venv_bin.mkdir(parents=True)
    (venv_bin / "python").symlink_to(tmp_path / "bin" / "python3")  # "import tactile_core" works
    env = {**os.environ, "PATH": f"{tmp_path / 'bin'}{os.pathsep}{os.environ['PATH']}"}

    def setup(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            ["bash", ".ci/setup", *args], cwd=tmp_path, env=env, capture_output=True, text=True
        )

    first = setup()  # no stamp: it builds (the fake stops it at `python3 -m venv`)
    assert first.returncode == 3 and "-m venv --clear .venv" in log.read_text(), first
    stamp = subprocess.run(
        "cat pyproject.toml .ci/setup <(python3 -VV) | sha256sum | cut -d' ' -f1",
        shell=True,
        executable="/bin/bash",
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    (tmp_path / ".venv" / ".setup-stamp").write_text(stamp + "\n")
    log.write_text("")
    kept = setup()
    assert kept.returncode == 0 and "up to date" in kept.stdout, kept
    assert "-m venv" not in log.read_text()
    assert setup("--rebuild").returncode == 3  # forced
    assert "-m venv --clear .venv" in log.read_text()
    log.write_text("")
    with open(tmp_path / "pyproject.toml", "a") as fh:
        fh.write("\n# a changed dependency\n")
    assert setup().returncode == 3 and "-m venv --clear .venv" in log.read_text()
    bad = setup("--fast")
    assert bad.returncode == 2 and "unknown option '--fast'" in bad.stderr


def test_the_nightly_report_shows_partial_results(tmp_path: Path) -> None:
    log = "\n".join(
        [
            "============ slowest durations ============",
            "12.00s call     tests/test_x.py::test_a",
            "0.34s setup    tests/test_x.py::test_a",
            "1.00s call     tests/test_x.py::test_b",
            "========= short test summary info =========",
            "PASSED tests/test_x.py::test_a",
            "FAILED tests/test_x.py::test_b - AssertionError: no",
        ]
    )
    tests = nightly.pytest_outcomes(log)
    assert tests == [
        {"test": "tests/test_x.py::test_a", "outcome": "passed", "duration_s": 12.3},
        {"test": "tests/test_x.py::test_b", "outcome": "failed", "duration_s": 1.0},
    ]
    record = {
        "step": "tests_test_x",
        "kind": "tests",
        "command": "python -m pytest -m nightly tests/test_x.py",
        "started_utc": "2026-12-23 23:00:00",
        "wall_s": 90.0,
        "returncode": 1,
        "passed": False,
        "load_average": [2.0, 2.0, 2.0],
        "log": "logs/tests_test_x.log",
        "commit": "abc1234",
        "tests": tests,
    }
    nightly.report(
        tmp_path, [record], "python -m benchmarks.nightly", ["soak_sapien"], running="soak_sapien"
    )
    md = (tmp_path / "nightly.md").read_text()
    assert "INCOMPLETE: 1 step(s) not run yet" in md and "NOT all passed" in md
    assert re.search(r"\| tests_test_x \| abc1234 \| 2026-12-23 23:00:00 \| 1\.5 \|", md), md
    assert "FAILED (exit 1, logs/tests_test_x.log)" in md
    assert "Running now: soak_sapien (progress in `logs/soak_sapien.log`)" in md
    data = json.loads((tmp_path / "nightly.json").read_text())
    assert data["complete"] is False and data["passed"] is False
    assert data["pending_steps"] == ["soak_sapien"] and data["total_wall_s"] == 90.0
    assert data["running_step"] == "soak_sapien"


def test_the_nightly_tier_runs_the_long_soaks_and_the_nightly_tests(tmp_path: Path) -> None:
    plan = nightly.steps(tmp_path, ["tests/test_x.py"])
    names = [s.name for s in plan]
    assert names == ["tests_test_x", "soak_pybullet", "soak_sapien"]
    sapien = " ".join(plan[2].command)
    assert "--episodes 1000 --cycles 200" in sapien and "--max-growth-mb-per-1000 20.0" in sapien
    assert "-m nightly" in " ".join(plan[0].command)


def test_the_short_soak_checks_everything_but_the_memory_slope() -> None:
    from benchmarks.soak import check

    row = {
        "bad_observations": 0,
        "outcomes": {"success": 4, "broken": 4, "dropped": 4},
        "rss_growth_mb_per_1000_episodes": 500.0,  # what 12 episodes after a warm-up can read
        "fds": [6.0, 6.0],
        "threads": [3.0, 3.0],
        "cycle_fd_growth": 0.0,
        "cycle_thread_growth": 0.0,
        "cycle_rss_growth_mb": 0.5,
    }
    assert check(row, max_growth_mb_per_1000=None) == []
    (slope,) = check(row, max_growth_mb_per_1000=20.0)
    assert "500.00 MB per 1000 episodes (limit 20.0)" in slope
    broken = {
        "bad_observations": 1,
        "outcomes": {"success": 4, "sim_error": 1},  # no broken object, and a simulator error
        "fds": [6.0, 9.0],
        "threads": [3.0, 4.0],
        "cycle_rss_growth_mb": 25.0,
    }
    failures = check({**row, **broken}, max_growth_mb_per_1000=None)
    assert len(failures) == 6, failures
