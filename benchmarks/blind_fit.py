"""Fit the blind baseline: the fixed jaw travel that succeeds most often, from a grid.

For every travel of the grid, :class:`tactile_core.BlindGraspPolicy` (close at 0.4 until the
jaw travel in ``proprio`` reaches it, then hold) runs the same seeded episodes (seeds
``seed .. seed + episodes - 1``, so every travel meets the same objects and variations), and
the table gives its success per object and overall. The best travel is the one of highest
overall success (ties: the middle one of the tied travels, the farthest from both edges of the
window). Written under ``--out`` (default ``benchmarks/results/blind_fit/<scenario>``):
``table.md``, ``results.json`` (every episode) and ``best.json`` (``travel_m``, its success).
``load_policy("blind")`` closes to :data:`tactile_core.envs.policies.BLIND_TRAVEL_M`, the best
travel of the fit on ``basic`` (copied from its ``best.json``)::

    python -m benchmarks.blind_fit --backend sapien --episodes 8
    python -m benchmarks.blind_fit --backend sapien --scenario varied --episodes 8 \\
        --travels 0.008:0.022:0.0015 --scripted

``--scripted`` also runs the scripted tactile baseline on the same episodes, for the
comparison the ``varied`` scenario is built for (a row ``scripted`` in the table).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results" / "blind_fit"


def parse_travels(text: str) -> list[float]:
    """``"A:B:STEP"`` (A to B inclusive, metres) or ``"X,Y,..."``; each in (0, 0.5] m."""
    try:
        if ":" in text:
            low, high, step = (float(v) for v in text.split(":"))
            if step <= 0 or high < low:
                raise ValueError
            travels = [round(v, 6) for v in np.arange(low, high + step / 2, step)]
        else:
            travels = [float(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(
            f"--travels {text!r}: write A:B:STEP (metres, A <= B, STEP > 0) or X,Y,..."
        ) from None
    for travel in travels:
        if not 0.0 < travel <= 0.5:
            raise ValueError(f"--travels: each travel must lie in (0, 0.5] m, got {travel:g}")
    return travels


def _run(job: dict[str, Any]) -> dict[str, Any]:
    """One grid point (a travel, or the scripted baseline) over the seeded episodes."""
    import gymnasium as gym

    import tactile_core as tc
    from tactile_core.envs.evaluation import evaluate

    env = gym.make(
        "TactileGrasp-v0",
        backend=job["backend"],
        scenario=job["scenario"],
        variation=job["variation"],
        image_size=job["image_size"],
    )
    try:
        if job["travel_m"] is None:
            policy: Any = tc.ScriptedGraspPolicy.for_env(env)
        else:
            policy = tc.BlindGraspPolicy(job["travel_m"])
        start = time.perf_counter()
        records = evaluate(env, policy, job["episodes"], job["seed"])
        seconds = time.perf_counter() - start
    finally:
        env.close()
    return {
        "policy": "scripted" if job["travel_m"] is None else f"blind:{job['travel_m']:g}",
        "travel_m": job["travel_m"],
        "seconds": seconds,
        "episodes": [{"seed": r.seed, "object": r.object, "outcome": r.outcome} for r in records],
    }


def summarise(row: dict[str, Any]) -> dict[str, Any]:
    """Successes per object and overall of one grid point's episodes."""
    per: dict[str, list[int]] = {}
    for ep in row["episodes"]:
        per.setdefault(ep["object"], []).append(int(ep["outcome"] == "success"))
    wins = sum(sum(v) for v in per.values())
    total = sum(len(v) for v in per.values())
    return {
        "per_object": {k: [sum(v), len(v)] for k, v in sorted(per.items())},
        "success": [wins, total],
        "success_rate": wins / total if total else 0.0,
        "outcomes": dict(Counter(ep["outcome"] for ep in row["episodes"])),
    }


def best_travel(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The travel of highest success; ties: the middle one of the tied travels."""
    blind = [r for r in rows if r["travel_m"] is not None]
    if not blind:
        raise ValueError("no blind travel was evaluated")
    top = max(r["summary"]["success_rate"] for r in blind)
    tied = sorted(
        (r for r in blind if r["summary"]["success_rate"] == top), key=lambda r: r["travel_m"]
    )
    chosen = tied[(len(tied) - 1) // 2]
    return {
        "travel_m": chosen["travel_m"],
        "success_rate": top,
        "success": chosen["summary"]["success"],
        "tied_travels_m": [r["travel_m"] for r in tied],
    }


def table(rows: Sequence[dict[str, Any]], meta: dict[str, Any]) -> str:
    objects = sorted({o for r in rows for o in r["summary"]["per_object"]})
    head = ["policy", "travel (mm)", *objects, "overall"]
    lines = [
        f"# Blind fit: {meta['scenario']} ({meta['variation']}), {meta['backend']}",
        "",
        f"Command: `{meta['command']}`",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for r in rows:
        s = r["summary"]
        cells = [
            r["policy"],
            "-" if r["travel_m"] is None else f"{r['travel_m'] * 1e3:.2f}",
            *(
                "{}/{}".format(*s["per_object"][o]) if o in s["per_object"] else "-"
                for o in objects
            ),
            "{}/{} ({:.0%})".format(*s["success"], s["success_rate"]),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    best = meta["best"]
    lines += [
        "",
        f"Best fixed travel: {best['travel_m'] * 1e3:.2f} mm, success {{}}/{{}} ({{:.0%}}).".format(
            *best["success"], best["success_rate"]
        ),
    ]
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--backend", default="sapien")
    parser.add_argument("--scenario", default="basic")
    parser.add_argument("--variation", default="trial", help="a variation level, or 'none'")
    parser.add_argument("--episodes", type=int, default=8, help="episodes per travel")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--travels", default="0.013:0.018:0.0005", help="A:B:STEP or X,Y,... (m)")
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--scripted", action="store_true", help="also run the scripted baseline")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    if args.workers < 1:
        parser.error(f"--workers must be >= 1, got {args.workers}")
    try:
        travels = parse_travels(args.travels)
    except ValueError as err:
        parser.error(str(err))
    variation = None if args.variation == "none" else args.variation
    base = {
        "backend": args.backend,
        "scenario": args.scenario,
        "variation": variation,
        "image_size": args.image_size,
        "episodes": args.episodes,
        "seed": args.seed,
    }
    points: list[float | None] = [*travels, *([None] if args.scripted else [])]
    jobs = [{**base, "travel_m": t} for t in points]
    out = args.out or RESULTS / args.scenario
    out.mkdir(parents=True, exist_ok=True)
    shown = " ".join(argv) if argv is not None else " ".join(sys.argv[1:])
    command = "python -m benchmarks.blind_fit " + shown
    rows: list[dict[str, Any]] = []

    def finished(row: dict[str, Any]) -> None:
        # Written after every grid point, so an interrupted fit keeps the points so far.
        row["summary"] = summarise(row)
        print(row["policy"], row["summary"]["per_object"], row["summary"]["success_rate"])
        rows.append(row)
        rows.sort(key=lambda r: (r["travel_m"] is None, r["travel_m"] or 0.0))
        if any(r["travel_m"] is not None for r in rows):
            write(out, rows, {**base, "variation": args.variation, "command": command})

    if args.workers == 1:
        for job in jobs:
            finished(_run(job))
    else:
        with ProcessPoolExecutor(args.workers) as pool:
            for future in as_completed([pool.submit(_run, job) for job in jobs]):
                finished(future.result())
    best = best_travel(rows)
    print(f"best travel {best['travel_m']:g} m: {best['success_rate']:.0%}; wrote {out}")
    return 0


def write(out: Path, rows: list[dict[str, Any]], meta: dict[str, Any]) -> None:
    """``results.json``, ``best.json`` and ``table.md`` of the grid points so far."""
    best = best_travel(rows)
    meta = {**meta, "best": best, "points_done": len(rows)}
    (out / "results.json").write_text(json.dumps({**meta, "rows": rows}, indent=1) + "\n")
    (out / "best.json").write_text(
        json.dumps({**best, "command": meta["command"]}, indent=1) + "\n"
    )
    (out / "table.md").write_text(table(rows, meta))


if __name__ == "__main__":
    raise SystemExit(main())
