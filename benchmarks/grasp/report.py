"""Tables and plots of a sweep, made from ``results.json`` alone.

    python -m benchmarks.grasp --report-only --out results/smoke

writes ``results.md`` (success rate per method and scenario, mean and spread over seeds, drop
and break rates, the cross-engine table; then each success rate with its 95% interval and one
verdict on the paper's order per scenario, decided by those intervals alone,
:mod:`benchmarks.grasp.stats`), ``batch_reward.png`` (the paper's training figure),
``success_rate.png`` (the paper's evaluation figure), ``transfer.md`` and ``transfer.json``
(trained on X, evaluated on Y, with intervals) and ``stats.json`` (the intervals and verdicts
as numbers). A preset marked ``plumbing_check`` (``smoke``) gets a banner saying that its
numbers test the pipeline, not the methods.
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from .presets import BASELINES, METHODS
from .stats import VERDICTS, Comparison, Estimate, compare, estimate, order_summary, order_verdict

ORDER = [*METHODS, *BASELINES]
STYLES: list[dict[str, Any]] = [
    {"marker": "o", "linestyle": "-"},
    {"marker": "s", "linestyle": "--", "markerfacecolor": "none"},
    {"marker": "^", "linestyle": "-."},
    {"marker": "x", "linestyle": ":"},
]
"""Line style per method in batch_reward.png (in METHODS order)."""
HATCHES = ("", "//", "..", "xx", "\\\\")


def _main_set(results: dict[str, Any]) -> list[dict[str, Any]]:
    """The evaluations of policies trained on the training backend (and the baseline): the
    main tables; the other training sets appear in the transfer table only."""
    main = results["train_backend"]
    return [e for e in results["evaluations"] if e.get("train_backend", main) == main]


def trial_outcomes(ev: dict[str, Any]) -> list[int]:
    """One evaluation job's trials as 1 (success) / 0, from its records, else (results.json
    written before records were kept) rebuilt exactly from the summary's rate and count."""
    if ev.get("records"):
        return [int(r["outcome"] == "success") for r in ev["records"]]
    n = int(ev["summary"]["episodes"])
    k = round(ev["summary"]["success_rate"] * n)
    return [1] * k + [0] * (n - k)


def _groups(
    evaluations: list[dict[str, Any]], default_set: str, scenarios: list[str] | None = None
) -> dict[tuple[str, str, str], list[list[int]]]:
    """(policy, train set, backend) -> trial outcomes per training seed, pooled over
    ``scenarios`` (None: all)."""
    pooled: dict[tuple[str, str, str], dict[Any, list[int]]] = defaultdict(
        lambda: defaultdict(list)
    )
    for ev in evaluations:
        if ev.get("status") != "ok" or (scenarios is not None and ev["scenario"] not in scenarios):
            continue
        key = (ev["policy"], ev.get("train_backend", default_set), ev["backend"])
        pooled[key][ev.get("seed")] += trial_outcomes(ev)
    return {key: list(by_seed.values()) for key, by_seed in pooled.items()}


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


def interval_section(results: dict[str, Any], backend: str) -> tuple[list[str], dict[str, Any]]:
    """Markdown lines and numbers: each method's success with its 95% interval per scenario,
    and the verdict on the paper's order (trials pooled over scenarios within each seed)."""
    main = results["train_backend"]
    evaluations = _main_set(results)
    scenarios = list(results["preset"]["scenarios"])
    lines = [
        f"### Success with 95% confidence intervals, evaluated on {backend}",
        "",
        "Hierarchical bootstrap (seeds resampled, then trials within each seed; fixed RNG), "
        "never narrower than the exact binomial interval of the pooled trials "
        "(`benchmarks/grasp/stats.py`).",
        "",
        "| method | " + " | ".join([*scenarios, "all scenarios"]) + " |",
        "|" + "---|" * (len(scenarios) + 2),
    ]
    numbers: dict[str, Any] = {"success": {}, "pairs": [], "summary": ""}
    pooled = _groups(evaluations, main)
    per_scenario = {s: _groups(evaluations, main, [s]) for s in scenarios}
    for policy in ORDER:
        key = (policy, main, backend)
        if key not in pooled:
            continue
        cells: list[Estimate | None] = [
            estimate(per_scenario[s][key]) if key in per_scenario[s] else None for s in scenarios
        ]
        total = estimate(pooled[key])
        lines.append(
            "| "
            + " | ".join([policy, *[c.cell() if c else "n/a" for c in cells], total.cell()])
            + " |"
        )
        numbers["success"][policy] = {
            **{s: c.to_dict() for s, c in zip(scenarios, cells, strict=True) if c},
            "all": total.to_dict(),
        }
    # One verdict per scenario (and for all pooled), each from the intervals of its own trials.
    verdicts: dict[str, str] = {}
    for scenario, groups in [*per_scenario.items(), ("all scenarios", pooled)]:
        verdicts[scenario] = order_summary(
            order_verdict(
                {m: groups[(m, main, backend)] for m in METHODS if (m, main, backend) in groups}
            )
        )
    pairs = order_verdict(
        {m: pooled[(m, main, backend)] for m in METHODS if (m, main, backend) in pooled}
    )
    summary = verdicts["all scenarios"]
    lines += [
        "",
        f"**Verdict on the paper's order (on {backend})**, from the intervals above "
        "(a pair is decided when its difference's 95% interval excludes 0):",
        "",
        "| scenario | verdict |",
        "|---|---|",
        *[f"| {scenario} | {text} |" for scenario, text in verdicts.items()],
        "",
        "Adjacent pairs, all scenarios pooled:",
        "",
    ]
    lines += [f"- {c.sentence()}" for c in pairs]
    lines.append("")
    numbers["pairs"] = [c.to_dict() for c in pairs]
    numbers["summary"] = summary
    numbers["verdicts"] = verdicts
    touch_lines, numbers["touch"] = touch_section(per_scenario, main, backend, scenarios)
    lines += touch_lines
    return lines, numbers


FUSION = ("DRQ-CMA", "DRQ-EF", "DRQ-LF")
"""The methods that fuse touch with vision; each is compared with the references below."""
TOUCH_REFERENCES = ("DRQ-SO", "blind")
"""Vision alone (segmentation only) and no sensing at all (the fitted fixed-travel policy)."""
_SHORT = {VERDICTS[0]: "beats it", VERDICTS[1]: "worse", VERDICTS[2]: "undecided"}


def _difference_cell(c: Comparison) -> str:
    return (
        f"{100 * c.difference:+.0f} [{100 * c.low:+.0f}, {100 * c.high:+.0f}] {_SHORT[c.verdict]}"
    )


def touch_section(
    per_scenario: dict[str, dict[tuple[str, str, str], list[list[int]]]],
    train_set: str,
    backend: str,
    scenarios: list[str],
) -> tuple[list[str], dict[str, list[dict[str, Any]]]]:
    """Does fusing touch help? Each fusion method against segmentation only and against the
    blind baseline, per scenario: the difference in success (points) with its 95% interval and
    one verdict on "the fusion method succeeds more often" (decided when the interval excludes
    0, as the paper's-order verdicts)."""
    numbers: dict[str, list[dict[str, Any]]] = {s: [] for s in scenarios}
    rows = []
    for method in FUSION:
        for reference in TOUCH_REFERENCES:
            cells = []
            for scenario in scenarios:
                groups = per_scenario[scenario]
                first, second = (
                    groups.get((method, train_set, backend)),
                    groups.get((reference, train_set, backend)),
                )
                if not first or not second:
                    cells.append("n/a")
                    continue
                comparison = compare(method, first, reference, second)
                numbers[scenario].append(comparison.to_dict())
                cells.append(_difference_cell(comparison))
            if any(c != "n/a" for c in cells):
                rows.append(f"| {method} | {reference} | " + " | ".join(cells) + " |")
    if not rows:
        return [], numbers
    lines = [
        f"**Does fusing touch help (on {backend})?** Each fusion method's success minus that of "
        "segmentation only (`DRQ-SO`, vision without touch) and of the `blind` baseline (no "
        'sensing), in points, with the difference\'s 95% interval; "beats it" when the '
        'interval lies above 0, "worse" when below.',
        "",
        "| method | against | " + " | ".join(scenarios) + " |",
        "|" + "---|" * (len(scenarios) + 2),
        *rows,
        "",
    ]
    return lines, numbers


def transfer_table(results: dict[str, Any]) -> list[dict[str, Any]]:
    """Rows of the transfer table: every (policy, training set) evaluated on every backend,
    success with its interval on each transfer scenario, the baselines beside them."""
    preset = results["preset"]
    scenarios = list(preset.get("train_set_scenarios") or preset["scenarios"])
    sets = results.get("train_sets") or [results["train_backend"]]
    rows = []
    for scenario in scenarios:
        groups = _groups(results["evaluations"], results["train_backend"], [scenario])
        for policy in ORDER:
            for train_set in sets:
                cells = {
                    backend: estimate(groups[(policy, train_set, backend)]).to_dict()
                    for backend in results["eval_backends"]
                    if (policy, train_set, backend) in groups
                }
                if cells:
                    trained_on = "-" if policy in BASELINES else train_set
                    rows.append(
                        {"policy": policy, "trained_on": trained_on, "scenario": scenario, **cells}
                    )
    return rows


def transfer_markdown(results: dict[str, Any], rows: list[dict[str, Any]]) -> str:
    backends = results["eval_backends"]
    scenarios = list(dict.fromkeys(row["scenario"] for row in rows)) or ["basic"]
    lines = [
        f"# Cross-engine transfer: preset `{results['preset']['name']}`",
        "",
        "Success with 95% intervals (bootstrap over seeds, then trials; never narrower than the "
        "exact binomial interval), one table per scenario. Rows: the policy and the engine(s) "
        "it was trained on (`a+b`: episodes alternating between engines); columns: the engine "
        "it was evaluated on.",
    ]
    for scenario in scenarios:
        lines += [
            "",
            f"## `{scenario}`",
            "",
            "| method | trained on | " + " | ".join(f"on {b}" for b in backends) + " |",
            "|" + "---|" * (len(backends) + 2),
        ]
        for row in (r for r in rows if r["scenario"] == scenario):
            cells = [Estimate(**row[b]).cell() if b in row else "n/a" for b in backends]
            lines.append(f"| {row['policy']} | {row['trained_on']} | " + " | ".join(cells) + " |")
    return "\n".join([*lines, ""])


def results_markdown(results: dict[str, Any]) -> str:
    return _results_markdown(results)[0]


def _results_markdown(results: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    preset = results["preset"]
    scenarios = list(preset["scenarios"])
    table = _rates(_main_set(results))
    stats: dict[str, Any] = {}
    train_backend = results["train_backend"]
    lines = [f"# Grasp benchmark: preset `{preset['name']}`", ""]
    if preset.get("plumbing_check", preset["name"] == "smoke"):
        lines += [
            f"> **Plumbing check, not a result.** Preset `{preset['name']}` trains each policy "
            "for a few hundred steps and evaluates one or two trials per cell: its numbers show "
            "that every stage of the pipeline runs, and say nothing about the methods. The "
            "intervals below are as wide as so few trials allow.",
            "",
        ]
    lines += [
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
        lines.append("")
        section, stats[backend] = interval_section(results, backend)
        lines += section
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
    return "\n".join(lines), stats


def coinciding_curves(curves: dict[str, tuple[np.ndarray, np.ndarray]]) -> list[list[str]]:
    """Groups (of two or more) of names whose (steps, values) curves are identical: a plot
    draws them on top of each other, so it says so."""
    groups: list[list[str]] = []
    for name, (steps, values) in curves.items():
        for group in groups:
            other_steps, other_values = curves[group[0]]
            if np.array_equal(steps, other_steps) and np.array_equal(values, other_values):
                group.append(name)
                break
        else:
            groups.append([name])
    return [g for g in groups if len(g) > 1]


def plot_batch_reward(results: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    by_method: dict[str, list[dict[str, list[float]]]] = defaultdict(list)
    main = results["train_backend"]
    for run in results["runs"]:
        if run.get("train_set", main) != main:
            continue  # the curves of the main training set (the paper's figure)
        if run.get("status") == "ok" and run["curve"]["step"]:
            by_method[run["method"]].append(run["curve"])
    means: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for method in METHODS:
        curves = by_method.get(method)
        if not curves:
            continue
        n = min(len(c["step"]) for c in curves)
        steps = np.asarray(curves[0]["step"][:n])
        values = np.stack([np.asarray(c["value"][:n]) for c in curves])
        means[method] = (steps, values.mean(0))
        # Curves of barely trained methods often coincide: marker and dash tell them apart.
        style = STYLES[list(METHODS).index(method) % len(STYLES)]
        ax.plot(steps, values.mean(0), label=method, markevery=max(1, n // 12), **style)
        if len(curves) > 1:
            ax.fill_between(steps, values.min(0), values.max(0), alpha=0.2)
    for group in coinciding_curves(means):
        ax.text(
            0.01,
            0.01,
            f"identical curves, drawn on top of each other: {', '.join(group)}",
            transform=ax.transAxes,
            fontsize=7,
        )
    ax.set_xlabel("environment step")
    ax.set_ylabel("batch reward")
    ax.set_title(f"Batch reward during training ({results['train_backend']})")
    if ax.get_legend_handles_labels()[0]:  # no finished curve yet: no empty legend
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_success(results: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = _rates(_main_set(results))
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
            ax.bar(x, means, width, yerr=errs, capsize=2, label=policy, hatch=HATCHES[i % 5])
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
    text, stats = _results_markdown(results)
    md.write_text(text)
    plot_batch_reward(results, out / "batch_reward.png")
    plot_success(results, out / "success_rate.png")
    rows = transfer_table(results)
    (out / "transfer.md").write_text(transfer_markdown(results, rows))
    (out / "transfer.json").write_text(json.dumps(rows, indent=1))
    (out / "stats.json").write_text(json.dumps(stats, indent=1))
    names = ("batch_reward.png", "success_rate.png", "transfer.md", "transfer.json", "stats.json")
    return [md, *(out / n for n in names)]
