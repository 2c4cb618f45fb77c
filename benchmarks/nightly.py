"""The nightly tier: the long runs that CI leaves out, in one command.

    python -m benchmarks.nightly             # everything; results in benchmarks/results/nightly
    python -m benchmarks.nightly --resume    # skip the steps already done there
    python -m benchmarks.nightly --list      # the steps, without running them
    python -m benchmarks.nightly --report    # write the report again from the steps done

Steps, each in its own process:

* ``soak_<backend>``: the long soaks of ``benchmarks.soak.LONG_SOAKS`` (1,000 SAPIEN and 100
  PyBullet episodes, then make/close cycles) with every check of the CI soak plus the bound on the
  resident memory's growth per 1,000 episodes, which only a long run measures;
* ``tests_<file>``: the full-budget versions of the slow tests (``-m nightly``), one pytest
  session per test file that holds some.

Each finished step writes ``steps/<step>.json`` (its command, exit code, start, wall and CPU
time and, for tests, each test's outcome and duration) and its log under ``logs/``; after every
step ``nightly.md`` and ``nightly.json`` are written again from all the steps there, so an
interrupted run shows what it had done (and ``--report`` adds the last line of the log of a step
that was stopped), and ``--resume`` carries on from it. The exit code is 1 when a step failed, 0
when every step passed.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import re
import resource
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .common import markdown_table
from .soak import LONG_SOAKS

REPO = Path(__file__).resolve().parents[1]
DEFAULT_OUT = REPO / "benchmarks" / "results" / "nightly"
NIGHTLY_MARK = "pytest.mark.nightly"


@dataclass(frozen=True)
class Step:
    """One nightly step: a name (file-safe) and the command that runs it from the repository."""

    name: str
    command: tuple[str, ...]
    kind: str  # "soak" or "tests"


def nightly_test_files() -> list[str]:
    """The test files that mark tests ``nightly`` (read, not imported: collecting would import
    torch and both engines before the first step)."""
    tests = REPO / "tests"
    return sorted(
        str(p.relative_to(REPO)) for p in tests.glob("test_*.py") if NIGHTLY_MARK in p.read_text()
    )


def steps(out: Path, test_files: list[str]) -> list[Step]:
    """Every nightly step, in the order they run (the shorter test sessions first)."""
    python = sys.executable
    found = [
        Step(
            f"tests_{Path(path).stem}",
            (python, "-m", "pytest", "-q", "-m", "nightly", "-p", "no:cacheprovider", "-rA",
             "--durations=0", "--durations-min=0", path),
            "tests",
        )
        for path in test_files
    ]  # fmt: skip
    # The shorter soak first (PyBullet's 100 episodes), so an interrupted night has results.
    for backend, (episodes, cycles, growth) in sorted(
        LONG_SOAKS.items(), key=lambda item: item[0] != "pybullet"
    ):
        found.append(
            Step(
                f"soak_{backend}",
                (python, "-m", "benchmarks.soak", "--backend", backend,
                 "--episodes", str(episodes), "--cycles", str(cycles), "--warmup", "30",
                 "--max-growth-mb-per-1000", str(growth), "--progress-every", "25",
                 "--out", str(out / "soak")),
                "soak",
            )
        )  # fmt: skip
    return found


_OUTCOME = re.compile(r"^(PASSED|FAILED|ERROR|XFAIL|XPASS) (\S+)")
_DURATION = re.compile(r"^\s*([0-9.]+)s (?:setup|call|teardown)\s+(\S+)")


def pytest_outcomes(log: str) -> list[dict[str, Any]]:
    """Each test of a pytest log written with ``-rA --durations=0``: its id, outcome and
    duration in seconds (setup, call and teardown summed), in the order of the summary."""
    seconds: dict[str, float] = {}
    cases: list[dict[str, Any]] = []
    for line in log.splitlines():
        if match := _DURATION.match(line):
            seconds[match[2]] = seconds.get(match[2], 0.0) + float(match[1])
        elif match := _OUTCOME.match(line):
            cases.append({"test": match[2], "outcome": match[1].lower()})
    for case in cases:
        case["duration_s"] = round(seconds.get(case["test"], 0.0), 1)
    return cases


def git_commit() -> str:
    done = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True
    )
    dirty = subprocess.run(
        ["git", "status", "--porcelain", "--untracked-files=no"],
        cwd=REPO,
        capture_output=True,
        text=True,
    ).stdout.strip()
    return done.stdout.strip() + (" (with uncommitted edits)" if dirty else "")


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            names = [ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    return f"{os.cpu_count()} CPUs ({cpu}), {platform.system()} {platform.release()}"


def run_step(step: Step, out: Path) -> dict[str, Any]:
    """Run one step with its output in ``logs/<step>.log``; return its record."""
    (out / "logs").mkdir(parents=True, exist_ok=True)
    log = out / "logs" / f"{step.name}.log"
    started = dt.datetime.now(dt.timezone.utc)
    t0 = time.perf_counter()
    cpu0 = _children_cpu_s()
    with open(log, "w") as fh:
        code = subprocess.run(
            step.command, cwd=REPO, stdout=fh, stderr=subprocess.STDOUT
        ).returncode
    cpu_s = _children_cpu_s() - cpu0
    record: dict[str, Any] = {
        "step": step.name,
        "kind": step.kind,
        "command": " ".join(_relative(part) for part in step.command),
        "started_utc": started.strftime("%Y-%m-%d %H:%M:%S"),
        "wall_s": round(time.perf_counter() - t0, 1),
        "cpu_s": round(cpu_s, 1),
        "returncode": code,
        "passed": code == 0,
        "commit": git_commit(),
        "load_average": list(os.getloadavg()),
        "log": str(log.relative_to(out)),
    }
    if step.kind == "tests":
        record["tests"] = pytest_outcomes(log.read_text(errors="replace"))
    else:
        backend = step.name.removeprefix("soak_")
        soak_json = out / "soak" / f"soak_{backend}.json"
        if soak_json.is_file():
            record["soak"] = json.loads(soak_json.read_text())
    return record


def _children_cpu_s() -> float:
    """User and system CPU seconds of the finished child processes so far (and theirs): the
    difference over a step is its CPU time, which a loaded machine does not inflate as it
    inflates the wall time."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _last_line(log: Path) -> str:
    """The last non-empty line of a log (how far an interrupted step had come)."""
    lines = [ln.strip() for ln in log.read_text(errors="replace").splitlines() if ln.strip()]
    return lines[-1] if lines else "(empty)"


def _relative(part: str) -> str:
    """A command part as a reader would type it from the repository root."""
    if part == sys.executable:
        return "python"
    return part.replace(f"{REPO}{os.sep}", "")


def report(
    out: Path,
    records: list[dict[str, Any]],
    command: str,
    pending: list[str],
    running: str | None = None,
) -> None:
    """Write ``nightly.json`` and ``nightly.md`` from the finished steps (and the one
    ``running`` now, whose log shows its progress)."""
    total = sum(r["wall_s"] for r in records)
    summary = {
        "command": command,
        "written_utc": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S"),
        "commit": git_commit(),
        "machine": machine(),
        "complete": not pending,
        "pending_steps": pending,
        "running_step": running,
        "passed": all(r["passed"] for r in records) and not pending,
        "total_wall_s": round(total, 1),
        "steps": records,
    }
    (out / "nightly.json").write_text(json.dumps(summary, indent=2) + "\n")
    status = "complete" if not pending else f"INCOMPLETE: {len(pending)} step(s) not run yet"
    lines = [
        "# Nightly tier",
        "",
        f"`{command}` on {summary['machine']}, commit {summary['commit']}; "
        f"written {summary['written_utc']} UTC; {status}; "
        f"{'every step passed' if summary['passed'] else 'NOT all passed'}; "
        f"{total / 60:.1f} min of step wall time.",
        "",
        markdown_table(
            [
                "step",
                "commit",
                "started (UTC)",
                "wall min",
                "CPU min",
                "load avg (1/5/15 min, at end)",
                "result",
            ],
            [
                [
                    r["step"],
                    r.get("commit", ""),
                    r["started_utc"],
                    f"{r['wall_s'] / 60:.1f}",
                    f"{r['cpu_s'] / 60:.1f}" if "cpu_s" in r else "",
                    " / ".join(f"{x:.1f}" for x in r["load_average"]),
                    "passed" if r["passed"] else f"FAILED (exit {r['returncode']}, {r['log']})",
                ]
                for r in records
            ],
        ),
    ]
    soaks = [r["soak"] for r in records if "soak" in r]
    if soaks:
        lines += [
            "",
            "## Long soaks",
            "",
            markdown_table(
                ["backend", "episodes", "env steps", "bad obs", "outcomes", "RSS MB (start, end)",
                 "growth MB / 1000 ep (bound)", "fds", "threads", "cycles: RSS, fds, threads",
                 "episodes wall s"],
                [
                    [
                        s["backend"], s["episodes"], s["env_steps"], s["bad_observations"],
                        ", ".join(f"{k} {v}" for k, v in sorted(s["outcomes"].items())),
                        f"{s['rss_mb'][0]:.0f}, {s['rss_mb'][1]:.0f}",
                        f"{s['rss_growth_mb_per_1000_episodes']:.2f} "
                        f"({s.get('checked', {}).get('max_growth_mb_per_1000')})",
                        f"{s['fds'][0]:.0f} -> {s['fds'][1]:.0f}",
                        f"{s['threads'][0]:.0f} -> {s['threads'][1]:.0f}",
                        f"{s['cycle_rss_growth_mb']:+.1f} MB, {s['cycle_fd_growth']:+.0f}, "
                        f"{s['cycle_thread_growth']:+.0f} ({s['cycles']})",
                        f"{s['episode_seconds']:.0f}",
                    ]
                    for s in soaks
                ],
            ),
        ]  # fmt: skip
    tests = [t for r in records for t in r.get("tests", [])]
    if tests:
        lines += [
            "",
            "## Full-budget tests",
            "",
            markdown_table(
                ["test", "outcome", "s"],
                [[t["test"], t["outcome"], t["duration_s"]] for t in tests],
            ),
        ]
    if running:
        lines += ["", f"Running now: {running} (progress in `logs/{running}.log`)."]
    stopped = [n for n in pending if n != running and (out / "logs" / f"{n}.log").is_file()]
    if stopped:
        lines += ["", "Started but not finished (stopped, or still running in another process):"]
        for name in stopped:
            log = out / "logs" / f"{name}.log"
            when = dt.datetime.fromtimestamp(log.stat().st_mtime, dt.timezone.utc)
            lines.append(
                f"* {name}: `logs/{name}.log`, last written {when:%Y-%m-%d %H:%M} UTC: "
                f"`{_last_line(log)}`"
            )
    if pending:
        resume = "python -m benchmarks.nightly --resume"  # carries on from every step done
        lines += ["", "Not finished yet: " + ", ".join(pending) + f" (`{resume}`)."]
    (out / "nightly.md").write_text("\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(DEFAULT_OUT), help="results folder")
    parser.add_argument("--resume", action="store_true", help="skip the steps already done")
    parser.add_argument("--list", action="store_true", help="print the steps and exit")
    parser.add_argument(
        "--report",
        action="store_true",
        help="only write nightly.md and nightly.json again from the steps done (after a run "
        "was stopped)",
    )
    parser.add_argument(
        "--only", nargs="+", default=None, metavar="STEP", help="run only these steps"
    )
    args = parser.parse_args(argv)
    out = Path(args.out).resolve()
    plan = steps(out, nightly_test_files())
    names = [s.name for s in plan]
    if args.only:
        unknown = sorted(set(args.only) - set(names))
        if unknown:
            parser.error(f"--only: unknown step(s) {unknown}; valid steps: {', '.join(names)}")
        plan = [s for s in plan if s.name in args.only]
    if args.list:
        for step in plan:
            print(f"{step.name}: {' '.join(_relative(p) for p in step.command)}")
        return 0
    given = sys.argv[1:] if argv is None else argv
    command = " ".join(["python -m benchmarks.nightly", *given])
    (out / "steps").mkdir(parents=True, exist_ok=True)
    if not (args.resume or args.report):
        for old in (out / "steps").glob("*.json"):
            old.unlink()
    records: dict[str, dict[str, Any]] = {
        p.stem: json.loads(p.read_text()) for p in sorted((out / "steps").glob("*.json"))
    }
    if args.report:
        # The command of the run that made the results, not this one's.
        summary = out / "nightly.json"
        if summary.is_file():
            command = json.loads(summary.read_text()).get("command", command)
        done = [records[n] for n in names if n in records]
        report(out, done, command, [n for n in names if n not in records])
        print(f"results: {out / 'nightly.md'}")
        return 0
    for step in plan:
        if step.name in records and args.resume:
            print(
                f"{step.name}: done before ({records[step.name]['wall_s'] / 60:.1f} min), skipped"
            )
            continue
        print(f"{step.name}: running ({' '.join(_relative(p) for p in step.command)})", flush=True)
        done_before = [records[n] for n in names if n in records]
        report(out, done_before, command, [n for n in names if n not in records], step.name)
        record = run_step(step, out)
        records[step.name] = record
        (out / "steps" / f"{step.name}.json").write_text(json.dumps(record, indent=2) + "\n")
        ordered = [records[n] for n in names if n in records]
        report(out, ordered, command, [n for n in names if n not in records])
        print(
            f"{step.name}: {'passed' if record['passed'] else 'FAILED'} "
            f"in {record['wall_s'] / 60:.1f} min",
            flush=True,
        )
    ordered = [records[n] for n in names if n in records]
    report(out, ordered, command, [n for n in names if n not in records])
    print(f"results: {out / 'nightly.md'}")
    return 0 if all(r["passed"] for r in ordered) and len(ordered) == len(names) else 1


if __name__ == "__main__":
    raise SystemExit(main())
