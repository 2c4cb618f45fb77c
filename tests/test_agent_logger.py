"""The run logger: CSV columns widen for late metrics; a resumed run's logs are cut back to its
checkpoint's step (CSV rows, torn lines, TensorBoard via purge_step); pending means survive."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest

from agents.logger import MeanTracker, RunLogger, truncate_csv


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_new_keys_widen_the_csv_and_resume_keeps_them(tmp_path) -> None:
    logger = RunLogger(tmp_path, tensorboard=False)
    logger.log("train", 1, {"sps": 10.0})  # before updates start: no update metrics yet
    logger.log("train", 2, {"sps": 11.0, "batch_reward": 0.25})
    logger.close()
    logger = RunLogger(tmp_path, tensorboard=False)  # no resume_step: appends
    logger.log("train", 3, {"sps": 12.0, "batch_reward": 0.5})
    logger.close()
    rows = _rows(tmp_path / "train.csv")
    assert [r["step"] for r in rows] == ["1", "2", "3"]
    assert [r["batch_reward"] for r in rows] == ["", "0.25", "0.5"]


def test_resume_step_cuts_every_log_back_to_the_checkpoint(tmp_path: Path) -> None:
    logger = RunLogger(tmp_path, tensorboard=False)
    for step in range(1, 7):
        logger.log("train", step, {"x": step / 10})
        if step % 2 == 0:
            logger.log("episode", step, {"episode": step // 2})
    logger.close()
    (tmp_path / "notes.csv").write_text("name,value\na,1\n")  # not a log: left alone
    (tmp_path / "train.csv.tmp").write_text("half a rewrite")  # crash mid-rewrite
    before = (tmp_path / "train.csv").read_bytes()

    logger = RunLogger(tmp_path, tensorboard=False, resume_step=4)
    assert not (tmp_path / "train.csv.tmp").exists()
    assert [r["step"] for r in _rows(tmp_path / "train.csv")] == ["1", "2", "3", "4"]
    assert [r["step"] for r in _rows(tmp_path / "episode.csv")] == ["2", "4"]
    kept = b"step,x\r\n1,0.1\r\n2,0.2\r\n3,0.3\r\n4,0.4\r\n"  # the same bytes as written
    assert before.startswith(kept) and (tmp_path / "train.csv").read_bytes() == kept
    logger.log("train", 5, {"x": 0.55})  # the resumed run logs steps 5 and 6 again
    logger.close()
    assert [r["x"] for r in _rows(tmp_path / "train.csv")] == ["0.1", "0.2", "0.3", "0.4", "0.55"]
    assert (tmp_path / "notes.csv").read_text() == "name,value\na,1\n"

    RunLogger(tmp_path, tensorboard=False, resume_step=0).close()  # a fresh run: header only
    assert _rows(tmp_path / "train.csv") == [] and _rows(tmp_path / "episode.csv") == []
    assert (tmp_path / "train.csv").read_text().startswith("step,x")


def test_truncation_drops_a_torn_last_line(tmp_path: Path) -> None:
    path = tmp_path / "train.csv"
    path.write_bytes(b"step,x\r\n1,0.1\r\n2,0.2\r\n3,0.")  # killed mid-write
    truncate_csv(path, 10)
    assert path.read_bytes() == b"step,x\r\n1,0.1\r\n2,0.2\r\n"
    untouched = path.stat().st_mtime_ns
    truncate_csv(path, 10)  # nothing to cut: the file is not rewritten
    assert path.stat().st_mtime_ns == untouched
    path.write_bytes(b"ste")  # not even a complete header
    truncate_csv(path, 10)
    assert not path.exists()
    other = tmp_path / "other.csv"
    other.write_bytes(b"name,value")  # not a log (no step column), no newline: kept as is
    truncate_csv(other, 10)
    assert other.read_bytes() == b"name,value"


def test_tensorboard_events_after_the_resume_step_are_purged(tmp_path: Path) -> None:
    pytest.importorskip("tensorboard")
    from test_agent_drq import tb_scalars

    logger = RunLogger(tmp_path)
    for step in range(1, 6):
        logger.log("train", step, {"x": float(step)})
    logger.log("eval", 5, {"y": 1.0})  # logged after the checkpoint, and not again
    logger.close()
    logger = RunLogger(tmp_path, resume_step=3)
    for step in (4, 5):
        logger.log("train", step, {"x": 10.0 * step})
    logger.close()
    scalars = tb_scalars(tmp_path)
    assert scalars["train/x"] == [(1, 1.0), (2, 2.0), (3, 3.0), (4, 40.0), (5, 50.0)]
    assert scalars.get("eval/y", []) == []


def test_mean_tracker_state_roundtrip() -> None:
    tracker = MeanTracker()
    tracker.add({"a": 1.0, "b": 0.1})
    tracker.add({"a": 2.0, "b": 0.2})
    tracker.add({"a": float("nan")})
    other = MeanTracker()
    other.load_state_dict(tracker.state_dict())
    means, restored = tracker.pop(), other.pop()
    assert restored["b"] == means["b"] == (0.1 + 0.2) / 2
    assert math.isnan(restored["a"]) and math.isnan(means["a"])
    assert other.pop() == {}
