"""Soak, the short one (slow, in CI): SAPIEN and PyBullet episodes with random, always-close and
scripted actions on ``more_objects``, then make/close cycles: every observation in its space, no
NaN, no simulator error, a success and a broken object among the outcomes, no leaked file
handles or threads, bounded memory over the cycles (``benchmarks/soak.py`` does the work).

The long-run memory slope (MB per 1,000 episodes) needs the long soak to be measured at all: it
is the nightly tier's (``python -m benchmarks.nightly`` runs ``benchmarks.soak.LONG_SOAKS``:
1,000 SAPIEN and 100 PyBullet episodes, every check of this test plus the slope's bound).
"""

from __future__ import annotations

import pytest

from benchmarks.soak import check, soak

pytestmark = pytest.mark.slow


@pytest.mark.parametrize(
    ("backend", "episodes", "warmup", "cycles"),
    [("sapien", 18, 6, 10), ("pybullet", 12, 6, 5)],
)
def test_short_soak(backend: str, episodes: int, warmup: int, cycles: int) -> None:
    # Each policy twice in the warm-up (every lazily made buffer exists before the counts are
    # taken), then each at least twice more; the cycles make and close fresh envs, measured
    # after three unmeasured ones (PyBullet's resident memory steps up once, by about 20 MB, at
    # the second cycle and is flat after it; the long soak's 20-200 cycles carry that step).
    row = soak(
        backend, episodes=episodes, cycles=cycles, image_size=64, warmup=warmup, cycle_warmup=3
    )
    print(row)
    assert check(row, max_growth_mb_per_1000=None) == [], row
