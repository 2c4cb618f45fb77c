"""agents.malloc: opt-in glibc tuning (run in a child process: it is process-wide)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from agents.malloc import tune_malloc

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    "kwargs",
    [{"mmap_threshold_bytes": 0}, {"trim_threshold_bytes": -5}, {"mmap_threshold_bytes": 1.5}],
)
def test_bad_thresholds_name_the_argument(kwargs: dict[str, object]) -> None:
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        tune_malloc(**kwargs)  # type: ignore[arg-type]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc mallopt is Linux-only")
def test_glibc_accepts_the_tuning_in_a_fresh_process() -> None:
    code = "import agents, agents.train, agents.malloc, ctypes;print(agents.malloc.tune_malloc())"
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "True"
