"""Tables and plots of a sweep, made from ``results.json`` alone.

    python -m benchmarks.grasp --report-only --out results/smoke

writes ``results.md`` (success rate per method and scenario, mean and spread over seeds, drop
and break rates, the cross-engine table and a plain statement of whether the paper's order
holds), ``batch_reward.png`` (the paper's training figure) and ``success_rate.png`` (the paper's
evaluation figure).
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from .presets import BASELINE, METHODS

ORDER = [*METHODS, BASELINE]


def _rates(evaluations: list[dict[str, Any]]) -> dict[tuple[str, str, str], dict[str, list]]:
    """(policy, backend, scenario) -> per-seed lists of success / dropped / broken rates."""
    table: dict[tuple[str, str, str], dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for ev in evaluations:
        if ev.get("status") != "ok":
            continue
        key = (ev["policy"], ev["backend"], ev["scenario"])
        for outcome in ("success", "dropped", "broken"):
            table[key][outcome].append(ev["summary"][f"{outcome}_rate"])
        table[key]["episodes"].append(ev["summary"]["episodes"])
    return table


def _cell(values: list[float]) -> str:
    if not values:
        return "n/a"
    mean = 100 * float(np.mean(values))
    if len(values) == 1:
        return f"{mean:.0f}%"
    return f"{mean:.0f} ± {100 * float(np.std(values)):.0f}%"


def paper_order_verdict(table: dict, backend: str, scenarios: list[str]) -> str:
    means = {}
    for method in METHODS:
        vals = [
            np.mean(table[(method, backend, s)]["success"])
            for s in scenarios
            if table.get((method, backend, s), {}).get("success")
        ]
        if vals:
            means[method] = float(np.mean(vals))
    needed = ("DRQ-CMA", "DRQ-EF", "DRQ-LF", "DRQ-SO")
    if not all(m in means for m in needed):
        return "The paper's order cannot be judged: some methods have no finished evaluation."
    cma_top = means["DRQ-CMA"] > max(means["DRQ-EF"], means["DRQ-LF"])
    so_last = means["DRQ-SO"] < min(means["DRQ-CMA"], means["DRQ-EF"], means["DRQ-LF"])
    summary = ", ".join(f"{m} {100 * v:.0f}%" for m, v in means.items())
    if cma_top and so_last:
        verdict = "holds"
    else:
        parts = []
        if not cma_top:
            parts.append("CMA is not above both EF and LF")
        if not so_last:
            parts.append("SO is not below all fusion methods")
        verdict = "does NOT hold (" + "; ".join(parts) + ")"
    return (
        f"Mean success over scenarios on {backend}: {summary}. The paper's order "
        f"(CMA above EF and LF, all above SO) {verdict} here."
    )


def results_markdown(results: dict[str, Any]) -> str:
    preset = results["preset"]
    scenarios = list(preset["scenarios"])
    table = _rates(results["evaluations"])
    train_backend = results["train_backend"]
    lines = [
        f"# Grasp benchmark: preset `{preset['name']}`",
        "",
        f"Trained on **{train_backend}** (scenario `basic`), {len(preset['seeds'])} seed(s) "
        f"{list(preset['seeds'])}, images {results['image_size']}x{results['image_size']}; "
        f"evaluated on {', '.join(results['eval_backends'])}. Cells: success rate, mean ± std "
        "over training seeds (the scripted baseline has no seeds).",
        "",
    ]
    for backend in results["eval_backends"]:
        cross = backend != train_backend
        title = f"Evaluated on {backend}" + (" (cross-engine)" if cross else "")
        lines += [f"## {title}", ""]
        header = [
            "method",
            *[f"{s} success" for s in scenarios],
            *[f"{s} dropped / broken" for s in scenarios],
            "trials/seed",
        ]
        lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        for policy in ORDER:
            cells = [table.get((policy, backend, s), {}) for s in scenarios]
            if not any(cells):
                continue
            row = [
                policy,
                *[_cell(c.get("success", [])) for c in cells],
                *[f"{_cell(c.get('dropped', []))} / {_cell(c.get('broken', []))}" for c in cells],
                str(int(max((e for c in cells for e in c.get("episodes", [])), default=0))),
            ]
            lines.append("| " + " | ".join(row) + " |")
        lines += ["", paper_order_verdict(table, backend, scenarios), ""]
    failed = [j for j in results["runs"] + results["evaluations"] if j.get("status") == "failed"]
    pending = [j for j in results["runs"] + results["evaluations"] if j.get("status") == "pending"]
    if failed or pending:
        lines += ["## Incomplete jobs", ""]
        lines += [f"- `{j['id']}`: failed: {j.get('error', '')}" for j in failed]
        lines += [f"- `{j['id']}`: pending" for j in pending]
        lines.append("")
    train_seconds = sum(r.get("seconds", 0.0) for r in results["runs"])
    eval_seconds = sum(e.get("seconds", 0.0) for e in results["evaluations"])
    lines += [
        f"Compute: {train_seconds / 60:.1f} min training, {eval_seconds / 60:.1f} min "
        "evaluation (summed over jobs; jobs ran in parallel).",
        "",
    ]
    return "\n".join(lines)


def plot_batch_reward(results: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    by_method: dict[str, list[dict[str, list[float]]]] = defaultdict(list)
    for run in results["runs"]:
        if run.get("status") == "ok" and run["curve"]["step"]:
            by_method[run["method"]].append(run["curve"])
    for method in METHODS:
        curves = by_method.get(method)
        if not curves:
            continue
        n = min(len(c["step"]) for c in curves)
        steps = np.asarray(curves[0]["step"][:n])
        values = np.stack([np.asarray(c["value"][:n]) for c in curves])
        ax.plot(steps, values.mean(0), label=method)
        if len(curves) > 1:
            ax.fill_between(steps, values.min(0), values.max(0), alpha=0.2)
    ax.set_xlabel("environment step")
    ax.set_ylabel("batch reward")
    ax.set_title(f"Batch reward during training ({results['train_backend']})")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_success(results: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = _rates(results["evaluations"])
    scenarios = list(results["preset"]["scenarios"])
    backends = results["eval_backends"]
    fig, axes = plt.subplots(1, len(backends), figsize=(6 * len(backends), 4), squeeze=False)
    width = 0.8 / len(ORDER)
    for ax, backend in zip(axes[0], backends, strict=True):
        for i, policy in enumerate(ORDER):
            vals = [table.get((policy, backend, s), {}).get("success", []) for s in scenarios]
            means = [100 * np.mean(v) if v else 0.0 for v in vals]
            errs = [100 * np.std(v) if len(v) > 1 else 0.0 for v in vals]
            x = np.arange(len(scenarios)) + (i - (len(ORDER) - 1) / 2) * width
            ax.bar(x, means, width, yerr=errs, capsize=2, label=policy)
        ax.set_xticks(np.arange(len(scenarios)), scenarios)
        ax.set_ylim(0, 105)
        ax.set_ylabel("success rate (%)")
        ax.set_title(f"Evaluated on {backend}")
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_report(out_dir: str | Path) -> list[Path]:
    """Regenerate every table and plot from ``out_dir/results.json``."""
    out = Path(out_dir)
    source = out / "results.json"
    try:
        results = json.loads(source.read_text())
    except json.JSONDecodeError as exc:  # a ValueError: a user error, named by its file
        raise ValueError(f"{source} is not valid JSON ({exc}); rerun the sweep") from exc
    md = out / "results.md"
    md.write_text(results_markdown(results))
    plot_batch_reward(results, out / "batch_reward.png")
    plot_success(results, out / "success_rate.png")
    return [md, out / "batch_reward.png", out / "success_rate.png"]
