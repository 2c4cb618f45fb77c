"""Run logging: one CSV per record kind (train, episode, eval) plus optional TensorBoard."""

from __future__ import annotations

import csv
import io
import math
import os
from collections import defaultdict
from pathlib import Path
from typing import Any

__all__ = ["MeanTracker", "RunLogger", "truncate_csv"]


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

    def state_dict(self) -> dict[str, dict[str, Any]]:
        """The pending sums and counts (plain floats and ints: checkpoint-safe)."""
        return {"sum": dict(self._sum), "count": dict(self._count)}

    def load_state_dict(self, state: dict[str, dict[str, Any]]) -> None:
        """Restore :meth:`state_dict` output (replacing what is pending)."""
        self._sum.clear()
        self._count.clear()
        self._sum.update({str(k): float(v) for k, v in state["sum"].items()})
        self._count.update({str(k): int(v) for k, v in state["count"].items()})


class RunLogger:
    """Append rows to ``out_dir/<kind>.csv`` and scalars to TensorBoard under ``<kind>/``.

    A CSV's columns are the union of the keys seen so far: a row with a new key (update
    metrics appear only once updates start) rewrites the file once with the wider header, and
    keys a row lacks are left empty. A resumed run reads the existing header back.

    Args:
        out_dir: folder of the CSV files (and of ``tb/``, the TensorBoard event files).
        tensorboard: also write TensorBoard scalars.
        resume_step: continue the logs of a run from its checkpoint at this step. Whatever a
            killed run logged after its last checkpoint is logged again by the resumed run, so
            every ``<kind>.csv`` in ``out_dir`` is first cut to its rows with ``step <=
            resume_step`` (each file rewritten atomically; a torn last line is dropped), and
            TensorBoard gets ``SummaryWriter(purge_step=resume_step + 1)``: readers (TensorBoard,
            ``EventAccumulator``) discard the earlier events at steps ``> resume_step``. ``0``
            starts the logs afresh. ``None`` (the default) keeps everything and appends.

    Rows reach the file at every :meth:`log`; :meth:`flush` also pushes TensorBoard's queued
    events and fsyncs the CSVs, so that after a :meth:`flush` a crash (even ``kill -9`` or a
    power loss for the CSVs) loses nothing logged before it. The trainer flushes right before
    writing each checkpoint.
    """

    def __init__(
        self,
        out_dir: str | os.PathLike[str],
        tensorboard: bool = True,
        resume_step: int | None = None,
    ) -> None:
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._files: dict[str, Any] = {}
        self._writers: dict[str, csv.DictWriter[str]] = {}
        self._tb = None
        if resume_step is not None:
            for leftover in self.out_dir.glob("*.csv.tmp"):  # a crash mid-rewrite
                leftover.unlink(missing_ok=True)
            for path in sorted(self.out_dir.glob("*.csv")):
                truncate_csv(path, resume_step)
        if tensorboard:
            # Imported lazily: tensorboard is slow to import and optional for library users.
            from torch.utils.tensorboard import SummaryWriter

            purge = None if resume_step is None else resume_step + 1
            self._tb = SummaryWriter(log_dir=str(self.out_dir / "tb"), purge_step=purge)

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
        # Imported on use: `import agents` stays free of tactile_core (trimesh, scipy: ~1 s).
        from tactile_core.base.atomic import atomic_write

        # Its temporary sibling is ``<name>.tmp``: __init__ removes one a crash left behind.
        with atomic_write(path, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=fields)
            writer.writeheader()
            writer.writerows(rows)
        return self._open(kind, fields)

    def flush(self) -> None:
        """Put everything logged so far on disk (CSVs fsync'ed, TensorBoard queue written)."""
        for fh in self._files.values():
            fh.flush()
            os.fsync(fh.fileno())
        if self._tb is not None:
            self._tb.flush()

    def close(self) -> None:
        """Flush and close all files."""
        for fh in self._files.values():
            fh.close()
        self._files.clear()
        self._writers.clear()
        if self._tb is not None:
            self._tb.close()
            self._tb = None


def truncate_csv(path: str | os.PathLike[str], step: int) -> None:
    """Keep the header and the rows with ``step <= step`` of a log CSV, atomically.

    Files whose first column is not ``step`` (not a :class:`RunLogger` log) are left alone. A
    last line without its newline (a write cut short by a crash) is dropped, as is a row whose
    step does not parse. A file left without even a complete header is removed. The file is
    rewritten through :func:`tactile_core.base.atomic.atomic_write`, and only when something
    changes.
    """
    path = Path(path)
    with open(path, newline="") as fh:
        text = fh.read()
    first_cell = text.split("\n", 1)[0].rstrip("\r").split(",", 1)[0]
    torn_header = "\n" not in text and "step".startswith(first_cell)
    if first_cell != "step" and not torn_header:
        return
    complete = text[: text.rfind("\n") + 1]  # "" when not even the header is complete
    if not complete:
        path.unlink(missing_ok=True)
        return
    rows = list(csv.reader(io.StringIO(complete, newline="")))
    header, body = rows[0], rows[1:]
    kept = [row for row in body if row and _step_of(row[0]) <= step]
    if len(kept) == len(body) and complete == text:
        return
    from tactile_core.base.atomic import atomic_write  # on use: keeps `import agents` light

    with atomic_write(path, "w", newline="") as fh:
        writer = csv.writer(fh)  # the dialect csv.DictWriter wrote the rows with
        writer.writerow(header)
        writer.writerows(kept)


def _step_of(cell: str) -> float:
    try:
        return float(cell)
    except ValueError:
        return math.inf
