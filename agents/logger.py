"""Run logging: one CSV per record kind (train, episode, eval) plus optional TensorBoard."""

from __future__ import annotations

import csv
import math
import os
from collections import defaultdict
from pathlib import Path
from typing import Any

__all__ = ["MeanTracker", "RunLogger"]


class MeanTracker:
    """Running means of scalar metrics between two log writes."""

    def __init__(self) -> None:
        self._sum: dict[str, float] = defaultdict(float)
        self._count: dict[str, int] = defaultdict(int)

    def add(self, metrics: dict[str, float]) -> None:
        for key, value in metrics.items():
            self._sum[key] += float(value)
            self._count[key] += 1

    def pop(self) -> dict[str, float]:
        """The means since the last ``pop`` (empty if nothing was added)."""
        out = {k: self._sum[k] / self._count[k] for k in self._sum}
        self._sum.clear()
        self._count.clear()
        return out


class RunLogger:
    """Append rows to ``out_dir/<kind>.csv`` and scalars to TensorBoard under ``<kind>/``.

    A CSV's columns are the union of the keys seen so far: a row with a new key (update
    metrics appear only once updates start) rewrites the file once with the wider header, and
    keys a row lacks are left empty. A resumed run reads the existing header back.
    """

    def __init__(self, out_dir: str | os.PathLike[str], tensorboard: bool = True) -> None:
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._files: dict[str, Any] = {}
        self._writers: dict[str, csv.DictWriter[str]] = {}
        self._tb = None
        if tensorboard:
            # Imported lazily: tensorboard is slow to import and optional for library users.
            from torch.utils.tensorboard import SummaryWriter

            self._tb = SummaryWriter(log_dir=str(self.out_dir / "tb"))

    def log(self, kind: str, step: int, metrics: dict[str, Any]) -> None:
        """Write one row ``{step, **metrics}`` of record kind ``kind``."""
        row = {"step": step, **metrics}
        writer = self._writers.get(kind) or self._open(kind, list(row))
        if any(key not in writer.fieldnames for key in row):
            writer = self._widen(
                kind, [*writer.fieldnames, *(k for k in row if k not in writer.fieldnames)]
            )
        writer.writerow(row)
        self._files[kind].flush()
        if self._tb is not None:
            for key, value in metrics.items():
                if isinstance(value, (int, float)) and not isinstance(value, bool):
                    if math.isfinite(value):
                        self._tb.add_scalar(f"{kind}/{key}", value, step)
                elif isinstance(value, bool):
                    self._tb.add_scalar(f"{kind}/{key}", float(value), step)

    def _open(self, kind: str, fields: list[str]) -> csv.DictWriter[str]:
        path = self.out_dir / f"{kind}.csv"
        exists = path.is_file() and path.stat().st_size > 0
        if exists:  # resumed run: keep the columns the file already has
            with open(path, newline="") as fh:
                fields = next(csv.reader(fh), fields)
        fh = open(path, "a", newline="")  # kept open for the run's lifetime
        writer = csv.DictWriter(fh, fieldnames=fields, extrasaction="ignore")
        if not exists:
            writer.writeheader()
        self._files[kind], self._writers[kind] = fh, writer
        return writer

    def _widen(self, kind: str, fields: list[str]) -> csv.DictWriter[str]:
        """Rewrite ``kind``.csv with more columns (atomically), then keep appending."""
        path = self.out_dir / f"{kind}.csv"
        self._files.pop(kind).close()
        del self._writers[kind]
        with open(path, newline="") as fh:
            rows = list(csv.DictReader(fh))
        tmp = path.with_suffix(".csv.tmp")
        with open(tmp, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=fields)
            writer.writeheader()
            writer.writerows(rows)
        os.replace(tmp, path)
        return self._open(kind, fields)

    def close(self) -> None:
        """Flush and close all files."""
        for fh in self._files.values():
            fh.close()
        self._files.clear()
        self._writers.clear()
        if self._tb is not None:
            self._tb.close()
            self._tb = None
