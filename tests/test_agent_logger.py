"""The CSV logger keeps metrics that first appear after the first row (update metrics)."""

from __future__ import annotations

import csv

from agents.logger import RunLogger


def test_new_keys_widen_the_csv_and_resume_keeps_them(tmp_path) -> None:
    logger = RunLogger(tmp_path, tensorboard=False)
    logger.log("train", 1, {"sps": 10.0})  # before updates start: no update metrics yet
    logger.log("train", 2, {"sps": 11.0, "batch_reward": 0.25})
    logger.close()
    logger = RunLogger(tmp_path, tensorboard=False)  # a resumed run appends
    logger.log("train", 3, {"sps": 12.0, "batch_reward": 0.5})
    logger.close()
    with open(tmp_path / "train.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["step"] for r in rows] == ["1", "2", "3"]
    assert [r["batch_reward"] for r in rows] == ["", "0.25", "0.5"]
