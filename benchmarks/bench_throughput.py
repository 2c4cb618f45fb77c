"""End-to-end training throughput of an earlier commit against the working tree, in one run.

The baseline commit is checked out into a temporary ``git worktree`` (removed at the end, also
on error; the checkout's own working tree and index are not touched), and ``python -m
agents.train`` runs in the baseline tree and in this tree alternately, ``--rounds`` times, the
order flipped every round so that a drift in machine load does not favour one side. Each run is
a subprocess of the same python with ``cwd`` and ``PYTHONPATH`` set to its own tree, so each
side runs its own code with the same installed packages.

Throughput is (env steps + gradient updates) per wall second, two ways: over the *window*
between the first and the last ``train.csv`` row (start-up, imports and the final save
excluded; rows are timestamped by polling the file, so the figure does not depend on what
either side's logger writes besides ``step`` and ``updates``) and over the whole process.

Each side keeps its own preset values; fields whose resolved value differs between the two
trees (read with ``--print-config``) are listed in a warning and in the report. Options for the
new code only go in ``--new-args``; each ``--new-args`` is one more variant of the new side.

    python -m benchmarks.bench_throughput --baseline 5a456d9 --steps 1000 --rounds 2
    python -m benchmarks.bench_throughput --baseline HEAD~1 --new-args "" --new-args "--num-envs 2"
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import math
import os
import shlex
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .common import markdown_table, write_outputs

#: Seconds between two looks at a running trainer's train.csv (the window's time resolution).
POLL_S = 0.05
#: Fields expected to differ between the trees: the run folder is per run.
IGNORED_FIELDS = frozenset({"out"})


@dataclass(frozen=True)
class Side:
    """One code tree and the trainer options it runs with."""

    name: str
    tree: Path
    args: tuple[str, ...] = ()


@dataclass(frozen=True)
class RunResult:
    """One training process: its polled train rows and the throughput figures."""

    side: str
    round: int
    process_s: float
    #: (seconds since the process started, env step, updates) for each train row, as first seen.
    rows: tuple[tuple[float, int, int], ...] = field(repr=False)

    @property
    def window_s(self) -> float:
        return self.rows[-1][0] - self.rows[0][0]

    @property
    def window_work(self) -> int:
        (_, s0, u0), (_, s1, u1) = self.rows[0], self.rows[-1]
        return (s1 + u1) - (s0 + u0)

    @property
    def window_throughput(self) -> float:
        """(env steps + updates) per second between the first and the last train row."""
        return self.window_work / self.window_s if self.window_s > 0 else math.nan

    @property
    def updating_rows(self) -> tuple[tuple[float, int, int], ...]:
        """The rows from the last one before updates started (``updates == 0``) to the end:
        the phase that most of a long run is made of, once the random steps are over."""
        idle = [i for i, (_, _, updates) in enumerate(self.rows) if updates == 0]
        return self.rows[idle[-1] if idle else 0 :]

    @property
    def updating_throughput(self) -> float:
        """(env steps + updates) per second over :attr:`updating_rows` (NaN without updates)."""
        rows = self.updating_rows
        (t0, s0, u0), (t1, s1, u1) = rows[0], rows[-1]
        return ((s1 + u1) - (s0 + u0)) / (t1 - t0) if t1 > t0 and u1 > u0 else math.nan

    @property
    def process_throughput(self) -> float:
        """(env steps + updates) per second of the whole process, start-up included."""
        _, steps, updates = self.rows[-1]
        return (steps + updates) / self.process_s

    def summary(self) -> dict[str, Any]:
        _, steps, updates = self.rows[-1]
        return {
            "side": self.side,
            "round": self.round,
            "env_steps": steps,
            "updates": updates,
            "process_s": self.process_s,
            "window_s": self.window_s,
            "window_throughput": self.window_throughput,
            "process_throughput": self.process_throughput,
            "updating_throughput": self.updating_throughput,
            "rows": [list(r) for r in self.rows],
        }


def repo_root() -> Path:
    """The root of the git checkout that holds this file (the 'new' tree)."""
    out = subprocess.run(
        ["git", "rev-parse", "--show-toplevel"],
        cwd=Path(__file__).resolve().parent,
        capture_output=True,
        text=True,
        check=True,
    )
    return Path(out.stdout.strip())


def describe_tree(tree: Path) -> str:
    """``<commit>`` of a tree, plus ``+ N changed files`` when its working tree is dirty."""
    head = _git(tree, "rev-parse", "--short", "HEAD").strip()
    dirty = [line for line in _git(tree, "status", "--porcelain").splitlines() if line]
    return f"{head} + {len(dirty)} changed files" if dirty else head


def _git(cwd: Path, *args: str) -> str:
    return subprocess.run(
        ["git", *args], cwd=cwd, capture_output=True, text=True, check=True
    ).stdout


@contextlib.contextmanager
def baseline_worktree(root: Path, rev: str) -> Iterator[Path]:
    """A detached worktree of ``rev`` under a temporary folder, removed on the way out."""
    try:
        commit = _git(root, "rev-parse", "--verify", f"{rev}^{{commit}}").strip()
    except subprocess.CalledProcessError:
        raise ValueError(f"--baseline {rev!r} is not a commit of {root}") from None
    with tempfile.TemporaryDirectory(prefix="bench-throughput-") as tmp:
        path = Path(tmp) / "baseline"
        # --detach: no branch is created, so nothing of the repository's refs changes.
        try:
            _git(root, "worktree", "add", "--detach", "--quiet", str(path), commit)
        except subprocess.CalledProcessError as exc:
            raise RuntimeError(f"git worktree add {rev}: {exc.stderr.strip()}") from None
        try:
            yield path
        finally:
            # --force: the runs may leave untracked files (__pycache__) in the tree.
            subprocess.run(
                ["git", "worktree", "remove", "--force", str(path)],
                cwd=root,
                capture_output=True,
                check=False,
            )
            subprocess.run(["git", "worktree", "prune"], cwd=root, capture_output=True)


def _env_for(tree: Path) -> dict[str, str]:
    # The tree first on the path: its packages shadow the editable install of this checkout.
    path = os.pathsep.join([str(tree), *filter(None, [os.environ.get("PYTHONPATH")])])
    return {**os.environ, "PYTHONPATH": path}


def resolved_config(side: Side, train_args: Sequence[str]) -> dict[str, str]:
    """The config ``python -m agents.train`` would run with in ``side.tree``: field -> repr."""
    cmd = [sys.executable, "-m", "agents.train", *train_args, *side.args, "--print-config"]
    done = subprocess.run(
        cmd, cwd=side.tree, env=_env_for(side.tree), capture_output=True, text=True
    )
    if done.returncode != 0:
        raise RuntimeError(f"{side.name}: {shlex.join(cmd)} failed: {done.stderr.strip()}")
    config = {}
    for line in done.stdout.splitlines():
        name, sep, value = line.partition(" = ")
        if sep and name.isidentifier():
            config[name] = value.split("  # ", 1)[0]  # drop the "picked from the env" note
    return config


def config_differences(base: dict[str, str], new: dict[str, str]) -> list[str]:
    """``field: baseline -> new`` for each field whose value differs or exists on one side."""
    missing = "(no such field)"
    return [
        f"{name}: {base.get(name, missing)} -> {new.get(name, missing)}"
        for name in sorted(set(base) | set(new))
        if name not in IGNORED_FIELDS and base.get(name) != new.get(name)
    ]


def read_train_rows(path: Path) -> list[tuple[int, int]]:
    """(step, updates) of each complete row of a train.csv (a torn last line is skipped)."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        return []
    complete = text[: text.rfind("\n") + 1]
    rows = []
    for row in csv.DictReader(complete.splitlines()):
        try:
            rows.append((int(float(row["step"])), int(float(row["updates"]))))
        except (KeyError, TypeError, ValueError):
            continue
    return rows


def run_training(
    side: Side, train_args: Sequence[str], out: Path, round_: int, timeout_s: float | None
) -> RunResult:
    """Train once in ``side.tree``, timestamping train.csv rows as they appear."""
    out.mkdir(parents=True)
    cmd = [sys.executable, "-m", "agents.train", *train_args, *side.args, "--out", str(out)]
    train_csv = out / "train.csv"
    seen: list[tuple[float, int, int]] = []
    with open(out / "stdout.log", "w") as log:
        start = time.perf_counter()
        proc = subprocess.Popen(
            cmd, cwd=side.tree, env=_env_for(side.tree), stdout=log, stderr=subprocess.STDOUT
        )
        try:
            while True:
                done = proc.poll() is not None
                now = time.perf_counter() - start
                rows = read_train_rows(train_csv)
                seen += [(now, s, u) for s, u in rows[len(seen) :]]
                if done:
                    break
                if timeout_s is not None and now > timeout_s:
                    raise RuntimeError(f"{side.name}: run {round_} exceeded {timeout_s} s")
                time.sleep(POLL_S)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        process_s = time.perf_counter() - start
    if proc.returncode != 0 or len(seen) < 2:
        tail = (out / "stdout.log").read_text()[-2000:]
        why = f"exit code {proc.returncode}" if proc.returncode else f"{len(seen)} train rows"
        raise RuntimeError(f"{side.name}: {shlex.join(cmd)} ({why}):\n{tail}")
    return RunResult(side.name, round_, process_s, tuple(seen))


def check_rows_expected(name: str, config: dict[str, str]) -> None:
    """The window needs two train rows: refuse a config that logs fewer, before any run."""
    try:
        total, every = int(config["total_steps"]), int(config["log_every"])
    except (KeyError, ValueError):
        return  # an unfamiliar config: run_training reports too few rows instead
    if total // every < 2:
        raise ValueError(
            f"{name}: total_steps={total} with log_every={every} logs {total // every} train "
            "row(s); the window needs at least 2 (raise --steps or lower --log-every in "
            "--extra-args)"
        )


def measure(
    sides: Sequence[Side],
    train_args: Sequence[str],
    rounds: int,
    work_dir: Path,
    timeout_s: float | None = None,
    on_result: Callable[[list[RunResult]], object] | None = None,
) -> list[RunResult]:
    """Every side once per round; the order is reversed every other round. ``on_result`` sees
    the results so far after each run (to save them: a long measurement cut off keeps them)."""
    results: list[RunResult] = []
    for r in range(rounds):
        order = sides if r % 2 == 0 else list(reversed(sides))
        for side in order:
            print(f"round {r}: {side.name} ...", flush=True)
            res = run_training(
                side, train_args, work_dir / f"r{r}-{_slug(side.name)}", r, timeout_s
            )
            print(
                f"  (steps+updates)/s: {res.window_throughput:.2f} in the window, "
                f"{res.updating_throughput:.2f} updating, {res.process_throughput:.2f} over the "
                f"process ({res.process_s:.0f} s)",
                flush=True,
            )
            results.append(res)
            if on_result is not None:
                on_result(results)
    return results


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() else "-" for c in name).strip("-")


KINDS = ("window", "updating", "process")


def summarise(sides: Sequence[Side], results: Sequence[RunResult]) -> dict[str, dict[str, float]]:
    """Per side with runs: median throughput of each kind and its ratio to the first side's."""
    out: dict[str, dict[str, float]] = {}
    for side in sides:
        mine = [r for r in results if r.side == side.name]
        if mine:
            out[side.name] = {"runs": len(mine)}
            for kind in KINDS:
                values = [getattr(r, f"{kind}_throughput") for r in mine]
                out[side.name][f"median_{kind}_throughput"] = statistics.median(values)
    base = out.get(sides[0].name)
    for stats in out.values():
        for kind in KINDS:
            key = f"median_{kind}_throughput"
            stats[f"{kind}_ratio"] = stats[key] / base[key] if base else math.nan
    return out


def report(meta: dict[str, Any], results: Sequence[RunResult], summary: dict[str, Any]) -> str:
    headers = ["side", "runs"]
    for kind in KINDS:
        headers += [f"median {kind} /s", "ratio"]
    lines = [
        "# Training throughput: baseline vs new",
        "",
        f"Command: `{meta['command']}`",
        "",
        f"Load average at start (1, 5, 15 min): {', '.join(f'{x:.2f}' for x in meta['load'])}"
        f" on {meta['cpus']} CPUs.",
        "",
        markdown_table(
            ["side", "tree", "extra options"],
            [[s["name"], s["tree"], s["args"] or "-"] for s in meta["sides"]],
        ),
        "",
        "Throughput = (env steps + updates) per wall second; *window*: between the first and "
        "the last train.csv row; *updating*: from the last row before updates start to the "
        "last row; *process*: the whole `python -m agents.train`, start-up included.",
        "",
        markdown_table(
            headers,
            [
                [name, s["runs"], *(s[f"{k}_{v}"] for k in KINDS for v in ("throughput", "ratio"))]
                for name, s in ((n, _flat(st)) for n, st in summary.items())
            ],
        ),
        "",
        markdown_table(
            ["round", "side", "env steps", "updates", "window s", "process s"]
            + [f"{k} /s" for k in KINDS],
            [
                [r.round, r.side, r.rows[-1][1], r.rows[-1][2], r.window_s, r.process_s]
                + [getattr(r, f"{k}_throughput") for k in KINDS]
                for r in results
            ],
        ),
    ]
    if meta["config_differences"]:
        lines += ["", "Config fields that differ (baseline -> new):", ""]
        lines += [f"- `{d}`" for d in meta["config_differences"]]
    return "\n".join(lines)


def _flat(stats: dict[str, float]) -> dict[str, float]:
    """``median_<kind>_throughput`` also as ``<kind>_throughput`` (for the table's rows)."""
    return {**stats, **{f"{k}_throughput": stats[f"median_{k}_throughput"] for k in KINDS}}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.bench_throughput",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--baseline", required=True, help="commit to compare against (REV)")
    parser.add_argument("--steps", type=int, help="--total-steps of every run (default: preset)")
    parser.add_argument("--rounds", type=int, default=2, help="runs per side (default 2)")
    parser.add_argument("--encoder", default="csca", help="--encoder of every run")
    parser.add_argument("--preset", default="cpu-small", help="--preset of every run")
    parser.add_argument(
        "--extra-args", default="", help="more agents.train options for both sides (one string)"
    )
    parser.add_argument(
        "--new-args",
        action="append",
        help="agents.train options for the new tree only; repeat for more variants of the new "
        "side (e.g. --new-args '' --new-args '--num-envs 2'). Default: one variant, no options",
    )
    parser.add_argument("--timeout", type=float, help="seconds before a single run is killed")
    parser.add_argument("--out", default="benchmarks/out/throughput", help="results folder")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    signal.signal(signal.SIGTERM, _exit_on_sigterm)
    if args.rounds < 1:
        parser.error(f"--rounds must be >= 1, got {args.rounds}")
    if args.steps is not None and args.steps < 1:
        parser.error(f"--steps must be >= 1, got {args.steps}")
    train_args = ["--preset", args.preset, "--encoder", args.encoder]
    train_args += [] if args.steps is None else ["--total-steps", str(args.steps)]
    train_args += ["--no-progress", *shlex.split(args.extra_args)]
    root = repo_root()
    load = os.getloadavg()
    try:
        with baseline_worktree(root, args.baseline) as base_tree:
            sides = [Side(f"baseline {args.baseline}", base_tree)]
            for variant in args.new_args or [""]:
                extra = tuple(shlex.split(variant))
                sides.append(Side(" ".join(["new", *extra]), root, extra))
            configs = {s.name: resolved_config(s, train_args) for s in sides}
            for side in sides:
                check_rows_expected(side.name, configs[side.name])
            # The new side's own options (--new-args) are the point of a variant, not drift.
            base_cfg = configs[sides[0].name]
            plain = [s for s in sides[1:] if not s.args]
            new_cfg = (
                configs[plain[0].name] if plain else resolved_config(Side("new", root), train_args)
            )
            differences = config_differences(base_cfg, new_cfg)
            if differences:
                print("WARNING: config fields differ between the trees (baseline -> new):")
                print("\n".join(f"  {d}" for d in differences), flush=True)
            meta: dict[str, Any] = {
                "command": "python -m benchmarks.bench_throughput "
                + shlex.join(sys.argv[1:] if argv is None else argv),
                "load": list(load),
                "cpus": os.cpu_count(),
                "python": sys.executable,
                "train_args": train_args,
                "sides": [
                    {"name": s.name, "tree": describe_tree(s.tree), "args": shlex.join(s.args)}
                    for s in sides
                ],
                "baseline_worktree": str(base_tree),
                "config_differences": differences,
            }
            expected = args.rounds * len(sides)

            def save(results: list[RunResult]) -> str:
                summary = summarise(sides, results)
                table = report(meta, results, summary)
                if len(results) < expected:
                    table += f"\n\nPartial: {len(results)} of {expected} runs so far."
                runs = [r.summary() for r in results]
                data = {**meta, "complete": len(results) == expected, "summary": summary}
                write_outputs(args.out, "throughput", {**data, "runs": runs}, table)
                return table

            with tempfile.TemporaryDirectory(prefix="bench-throughput-runs-") as work:
                results = measure(sides, train_args, args.rounds, Path(work), args.timeout, save)
    except (ValueError, RuntimeError) as exc:
        parser.exit(2, f"{parser.prog}: error: {exc}\n")
    print(save(results))
    return 0


def _exit_on_sigterm(signum: int, frame: Any) -> None:
    # SystemExit unwinds through the finally blocks: the trainer is killed, the worktree removed.
    raise SystemExit(128 + signum)


if __name__ == "__main__":
    raise SystemExit(main())
