"""Training curves of one run as a PNG: batch reward, episode return, success, outcome rates.

python -m agents.plot runs/x            # writes runs/x/curves.png
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path


def _columns(path: Path, names: list[str]) -> dict[str, list[tuple[float, float]]]:
    out: dict[str, list[tuple[float, float]]] = {n: [] for n in names}
    if not path.is_file():
        return out
    with open(path, newline="") as fh:
        for row in csv.DictReader(fh):
            for name in names:
                cell = row.get(name, "")
                if cell not in ("", "nan"):
                    out[name].append((float(row["step"]), float(cell)))
    return out


def plot_run(run_dir: str | Path, out: str | Path | None = None) -> Path:
    """Plot ``train.csv``, ``episode.csv`` and ``eval.csv`` of ``run_dir``; return the PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run = Path(run_dir)
    train = _columns(run / "train.csv", ["batch_reward"])
    rates = ["success_rate", "dropped_rate", "broken_rate"]
    episode = _columns(run / "episode.csv", ["return", *rates])
    evaluation = _columns(run / "eval.csv", ["success_rate", "mean_return"])
    fig, axes = plt.subplots(1, 4, figsize=(17, 3.6))
    panels = [
        (axes[0], [("batch reward", train["batch_reward"])], "batch reward (mean of batch)"),
        (
            axes[1],
            [("train episode", episode["return"]), ("eval mean", evaluation["mean_return"])],
            "episode return",
        ),
        (
            axes[2],
            [
                ("train (last 20 episodes)", episode["success_rate"]),
                ("eval", evaluation["success_rate"]),
            ],
            "success rate",
        ),
        (
            axes[3],
            [(name.removesuffix("_rate"), episode[name]) for name in rates],
            "train outcomes (last 20 episodes)",
        ),
    ]
    for ax, series, title in panels:
        for label, points in series:
            if points:
                xs, ys = zip(*points, strict=True)
                ax.plot(xs, ys, marker="o" if len(xs) < 20 else None, label=label)
        ax.set_title(title)
        ax.set_xlabel("environment step")
        ax.legend(fontsize=8)
    fig.suptitle(run.name)
    fig.tight_layout()
    path = Path(out) if out else run / "curves.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m agents.plot",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("run_dir", help="a folder written by python -m agents.train")
    parser.add_argument("--out", help="PNG path (default RUN_DIR/curves.png)")
    args = parser.parse_args(argv)
    print(plot_run(args.run_dir, args.out))


if __name__ == "__main__":
    main()
