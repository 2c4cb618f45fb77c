"""Benchmark the fusion encoders: parameters, multiply-adds, peak RAM and forward+backward time.

Each encoder is measured in a fresh subprocess so that its peak resident set size (RSS, from
``resource.getrusage``) is its own; ratios are against the early-fusion (EF) encoder measured in
the same run. Writes ``encoders.json`` and ``encoders.md`` under ``--out``.

Usage (from the repository root)::

    python benchmarks/bench_encoders.py --batch 216 --image-size 128 --reps 3
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_ENCODERS = ("ef", "lf", "so", "csca")
REFERENCE = "ef"
#: Acceptance target: CSCA forward+backward at batch 216, 128x128, one frame per modality.
CSCA_PEAK_LIMIT_GIB = 6.0
GIB = 1024**3

# Let the script run from a checkout without installing the package.
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))


def _rss_peak_bytes() -> int:
    # ru_maxrss is in KiB on Linux (bytes on macOS).
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak if sys.platform == "darwin" else peak * 1024


def _attention_flops(query, key, value, *args: Any, out_shape: Any = None, **kwargs: Any) -> int:
    """FLOPs of softmax(Q K^T) V from the (B, heads, N, d) shapes (QK^T plus AV, 2 per MAC)."""
    b, h, n_q, d_qk = query
    n_k, d_v = key[-2], value[-1]
    return 2 * b * h * n_q * n_k * (d_qk + d_v)


def measure(name: str, batch: int, image_size: int, frames: int, reps: int, threads: int) -> dict:
    """Measure one encoder in this process (call in a fresh subprocess for a clean RSS peak)."""
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    import encoders

    torch.set_num_threads(threads)
    torch.manual_seed(0)
    rss_before = _rss_peak_bytes()
    encoder = encoders.make_encoder(
        name, seg_channels=frames, tactile_channels=frames, image_size=image_size
    )
    params = sum(p.numel() for p in encoder.parameters())

    def inputs(n: int) -> tuple[Any, Any]:
        shape = (n, frames, image_size, image_size)
        seg = torch.randint(0, 3, shape, dtype=torch.uint8)
        return seg, torch.randint(0, 256, shape, dtype=torch.uint8)

    # Every op is per-sample, so counting one sample and scaling by the batch is exact and
    # avoids an extra full-batch forward. FLOPs / 2 = multiply-adds.
    # FlopCounterMode has no formula for the fused CPU attention kernel; give it one.
    mapping = {torch.ops.aten._scaled_dot_product_flash_attention_for_cpu: _attention_flops}
    with torch.no_grad(), FlopCounterMode(display=False, custom_mapping=mapping) as counter:
        encoder(*inputs(1))
    macs = counter.get_total_flops() // 2 * batch

    seg, tactile = inputs(batch)
    times = []
    for rep in range(reps + 1):  # first rep is warm-up (allocator, kernel selection)
        encoder.zero_grad(set_to_none=True)
        start = time.perf_counter()
        encoder(seg, tactile).square().mean().backward()
        elapsed = time.perf_counter() - start
        if rep:
            times.append(elapsed)
    peak = _rss_peak_bytes()
    return {
        "encoder": name,
        "params": params,
        "gmacs_forward": macs / 1e9,
        "peak_rss_gib": peak / GIB,
        "peak_over_baseline_gib": (peak - rss_before) / GIB,
        "fwd_bwd_s": statistics.median(times),
        "fwd_bwd_times_s": times,
    }


def _run_worker(name: str, args: argparse.Namespace) -> dict:
    cmd = [
        sys.executable,
        str(Path(__file__).resolve()),
        "--worker",
        name,
        "--batch",
        str(args.batch),
        "--image-size",
        str(args.image_size),
        "--frames",
        str(args.frames),
        "--reps",
        str(args.reps),
        "--threads",
        str(args.threads),
    ]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO_ROOT), env.get("PYTHONPATH")]))
    env.setdefault("OMP_NUM_THREADS", str(args.threads))
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"benchmark worker for {name!r} failed:\n{proc.stderr[-4000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _torch_version() -> str:
    import torch

    return torch.__version__


def _table(rows: list[dict]) -> str:
    header = (
        "| encoder | params | GMACs fwd | peak RSS GiB | over baseline GiB | fwd+bwd s "
        "| params x EF | MACs x EF | peak x EF | time x EF |\n"
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    )
    lines = [header]
    for r in rows:
        lines.append(
            f"| {r['encoder']} | {r['params']:,} | {r['gmacs_forward']:.1f} | "
            f"{r['peak_rss_gib']:.2f} | {r['peak_over_baseline_gib']:.2f} | {r['fwd_bwd_s']:.2f} | "
            f"{r['params_ratio']:.2f} | {r['macs_ratio']:.2f} | {r['peak_ratio']:.2f} | "
            f"{r['time_ratio']:.2f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=216)
    parser.add_argument("--image-size", type=int, default=128)
    parser.add_argument("--frames", type=int, default=1, help="channels per modality")
    parser.add_argument("--reps", type=int, default=3, help="timed reps after one warm-up")
    parser.add_argument("--threads", type=int, default=2, help="torch.set_num_threads")
    parser.add_argument("--encoders", nargs="+", default=list(DEFAULT_ENCODERS))
    parser.add_argument("--out", type=Path, default=REPO_ROOT / "benchmarks" / "out")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    for field in ("batch", "image_size", "frames", "reps", "threads"):
        if getattr(args, field) < 1:
            parser.error(f"--{field.replace('_', '-')} must be >= 1")

    if args.worker:
        result = measure(
            args.worker, args.batch, args.image_size, args.frames, args.reps, args.threads
        )
        print(json.dumps(result))
        return 0

    load_at_start = round(os.getloadavg()[0], 2)
    names = list(dict.fromkeys([REFERENCE, *args.encoders]))  # EF first: it is the reference
    rows = []
    for name in names:
        print(f"measuring {name} (batch {args.batch}, {args.image_size}px) ...", flush=True)
        rows.append(_run_worker(name, args))
    ref = rows[0]
    for r in rows:
        r["params_ratio"] = r["params"] / ref["params"]
        r["macs_ratio"] = r["gmacs_forward"] / ref["gmacs_forward"]
        r["peak_ratio"] = r["peak_over_baseline_gib"] / ref["peak_over_baseline_gib"]
        r["time_ratio"] = r["fwd_bwd_s"] / ref["fwd_bwd_s"]
    rows = [r for r in rows if r["encoder"] in args.encoders]

    table = _table(rows)
    config = {
        "batch": args.batch,
        "image_size": args.image_size,
        "frames_per_modality": args.frames,
        "reps": args.reps,
        "threads": args.threads,
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
        "python": platform.python_version(),
        "torch": _torch_version(),
        # The CPU may be shared: a load above the core count inflates times (not RAM).
        "load_avg_1min_at_start": load_at_start,
        "cpu_count": os.cpu_count(),
    }
    notes = [
        f"Config: {json.dumps(config)}.",
        "GMACs: forward multiply-adds for the batch (FlopCounterMode FLOPs / 2).",
        "Peak RSS: process high-water mark during one warm-up + timed forward+backward passes; "
        "'over baseline' subtracts the RSS after importing torch. Ratios use 'over baseline'.",
        "fwd+bwd s: median wall time of the timed reps.",
    ]
    csca = next((r for r in rows if r["encoder"] == "csca"), None)
    if csca is not None and args.batch == 216 and args.image_size == 128 and args.frames == 1:
        ok = csca["peak_rss_gib"] < CSCA_PEAK_LIMIT_GIB
        notes.append(
            f"Acceptance (CSCA peak RSS < {CSCA_PEAK_LIMIT_GIB} GiB): "
            f"{'PASS' if ok else 'FAIL'} ({csca['peak_rss_gib']:.2f} GiB)."
        )
    markdown = table + "\n\n" + "\n".join(f"- {n}" for n in notes) + "\n"
    print(markdown)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "encoders.md").write_text(markdown)
    (args.out / "encoders.json").write_text(
        json.dumps({"config": config, "results": rows}, indent=2) + "\n"
    )
    print(f"wrote {args.out / 'encoders.md'} and {args.out / 'encoders.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
