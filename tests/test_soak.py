"""Soak (slow, in CI): 1,000 SAPIEN and 100 PyBullet episodes with random, always-close and
scripted actions, then make/close cycles; every observation in its space, no NaN, bounded
memory, no leaked file handles or threads (``benchmarks/soak.py`` does the work and reports)."""

from __future__ import annotations

import pytest

from benchmarks.soak import soak

pytestmark = pytest.mark.slow


@pytest.mark.parametrize(
    ("backend", "episodes", "cycles", "max_growth_mb_per_1000"),
    [("sapien", 1000, 200, 20.0), ("pybullet", 100, 20, 200.0)],
)
def test_soak(backend: str, episodes: int, cycles: int, max_growth_mb_per_1000: float) -> None:
    row = soak(backend, episodes=episodes, cycles=cycles, image_size=64, warmup=30)
    print(row)
    assert row["bad_observations"] == 0, row
    assert row["outcomes"].get("sim_error", 0) == 0, row
    assert row["outcomes"].get("success", 0) > 0 and row["outcomes"].get("broken", 0) > 0
    assert row["rss_growth_mb_per_1000_episodes"] < max_growth_mb_per_1000, row
    assert row["fds"][1] <= row["fds"][0] + 2 and row["cycle_fd_growth"] <= 2, row
    assert row["threads"][1] <= row["threads"][0] and row["cycle_thread_growth"] <= 0, row
    assert row["cycle_rss_growth_mb"] < 20.0, row
