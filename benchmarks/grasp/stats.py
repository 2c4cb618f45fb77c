"""Success rates with confidence intervals, and whether the data decide the paper's order.

A method's trials come in groups, one per training seed (the scripted baseline: one group). The
success rate is the mean of the per-seed rates; its 95% interval is a hierarchical bootstrap:
each replicate resamples the seeds with replacement and then, within each drawn seed, its
trials with replacement (trial outcomes are 0/1, so a seed's resampled rate is an exact
Binomial(n, p) / n draw). Resampling seeds is what makes two seeds honest: the spread between
training runs, not only the trial count, sets the width.

The bootstrap alone is blind where trials are few or all alike: 0 successes in 2 trials
resample to 0 every time, a "0% [0, 0]" interval. So every interval is also at least as wide as
the exact binomial one of the pooled trials (Clopper-Pearson: 0 of 2 is [0, 84%]), and a
difference's interval at least as wide as the MOVER interval built from the two exact ones
(Newcombe's construction: 2 of 2 against 0 of 2 does not decide). With many trials and
several seeds the bootstrap is the wider and decides; with few, the binomial bound does.

Two methods are compared by the bootstrap of the difference of their rates (independent
replicates of each): its 95% interval and the probability that the first beats the second
(the share of replicates with a positive difference, ties counted half). A pair of the paper's
order (CMA > EF > LF > SO) is ``supported`` when the difference's interval lies above 0,
``contradicted`` when it lies below 0, else ``undecided: the intervals overlap``. The RNG is
fixed, so the same results give the same report.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from tactile_core.base.validation import require_int_range, require_range

BOOTSTRAP_REPLICATES = 10_000
CONFIDENCE = 0.95
BOOTSTRAP_SEED = 20_240_613
"""Fixed: a report regenerated from the same results.json shows the same intervals."""
PAPER_ORDER: tuple[str, ...] = ("DRQ-CMA", "DRQ-EF", "DRQ-LF", "DRQ-SO")
VERDICTS: tuple[str, ...] = ("supported", "contradicted", "undecided: the intervals overlap")

Groups = Sequence["Sequence[float] | np.ndarray"]
"""Trial outcomes (1 success, 0 not) grouped by training seed."""


@dataclass(frozen=True)
class Estimate:
    rate: float
    """Mean over seeds of the per-seed success rate."""
    low: float
    high: float
    """The interval (``CONFIDENCE``): the bootstrap's, widened to the exact binomial one."""
    seeds: int
    trials: int
    """Trials in all (summed over seeds)."""

    def cell(self) -> str:
        """``"55% [40, 70]"``: the rate and its interval, in percent."""
        return f"{100 * self.rate:.0f}% [{100 * self.low:.0f}, {100 * self.high:.0f}]"

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class Comparison:
    first: str
    second: str
    difference: float
    """Rate of ``first`` minus rate of ``second``."""
    low: float
    high: float
    p_first_better: float
    """Share of bootstrap replicates in which ``first`` beats ``second`` (ties count half)."""
    verdict: str
    """One of :data:`VERDICTS`, for the claim "``first`` > ``second``"."""

    def sentence(self) -> str:
        return (
            f"{self.first} > {self.second}: {self.verdict} (difference "
            f"{100 * self.difference:+.0f} points, 95% CI [{100 * self.low:+.0f}, "
            f"{100 * self.high:+.0f}], P({self.first} better) = {self.p_first_better:.2f})"
        )

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _checked(field: str, groups: Groups) -> list[np.ndarray]:
    arrays = [np.asarray(g, dtype=float).reshape(-1) for g in groups]
    arrays = [a for a in arrays if a.size]
    if not arrays:
        raise ValueError(f"{field} must hold at least one seed with at least one trial")
    for i, a in enumerate(arrays):
        if not np.isin(a, (0.0, 1.0)).all():
            raise ValueError(f"{field}[{i}] must hold trial outcomes 0 or 1, got {a.tolist()}")
    return arrays


def bootstrap_rates(
    groups: Groups,
    replicates: int = BOOTSTRAP_REPLICATES,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """``replicates`` hierarchical-bootstrap replicates of the mean per-seed success rate."""
    require_int_range("replicates", replicates, 1)
    arrays = _checked("groups", groups)
    rng = np.random.default_rng(BOOTSTRAP_SEED) if rng is None else rng
    n = np.array([a.size for a in arrays])
    p = np.array([a.mean() for a in arrays])
    picks = rng.integers(len(arrays), size=(replicates, len(arrays)))
    # A drawn seed's trials resampled with replacement: for 0/1 outcomes, Binomial(n, p) / n.
    return (rng.binomial(n[picks], p[picks]) / n[picks]).mean(axis=1)


def clopper_pearson(
    successes: int, trials: int, confidence: float = CONFIDENCE
) -> tuple[float, float]:
    """Exact (Clopper-Pearson) binomial interval of ``successes`` in ``trials``."""
    require_int_range("trials", trials, 1)
    require_int_range("successes", successes, 0, trials)
    require_range("confidence", confidence, 0.0, 1.0, low_inclusive=False, high_inclusive=False)
    from scipy.stats import beta  # on use: the report's import stays light

    alpha = 1.0 - confidence
    low = 0.0 if successes == 0 else float(beta.ppf(alpha / 2, successes, trials - successes + 1))
    high = (
        1.0
        if successes == trials
        else float(beta.ppf(1 - alpha / 2, successes + 1, trials - successes))
    )
    return low, high


def _pooled(arrays: list[np.ndarray]) -> tuple[int, int]:
    """(successes, trials) over every seed."""
    return int(sum(a.sum() for a in arrays)), int(sum(a.size for a in arrays))


def _interval(values: np.ndarray, confidence: float) -> tuple[float, float]:
    tail = 50 * (1 - confidence)
    low, high = np.percentile(values, [tail, 100 - tail])
    return float(low), float(high)


def estimate(
    groups: Groups,
    confidence: float = CONFIDENCE,
    replicates: int = BOOTSTRAP_REPLICATES,
    rng: np.random.Generator | None = None,
) -> Estimate:
    """Success rate of grouped trials with its hierarchical-bootstrap interval, widened to the
    exact binomial interval of the pooled trials (never narrower than the trial count allows)."""
    require_range("confidence", confidence, 0.0, 1.0, low_inclusive=False, high_inclusive=False)
    arrays = _checked("groups", groups)
    low, high = _interval(bootstrap_rates(arrays, replicates, rng), confidence)
    exact_low, exact_high = clopper_pearson(*_pooled(arrays), confidence)
    low, high = min(low, exact_low), max(high, exact_high)
    rate = float(np.mean([a.mean() for a in arrays]))
    return Estimate(rate, low, high, len(arrays), int(sum(a.size for a in arrays)))


def compare(
    first: str,
    first_groups: Groups,
    second: str,
    second_groups: Groups,
    confidence: float = CONFIDENCE,
    replicates: int = BOOTSTRAP_REPLICATES,
) -> Comparison:
    """Bootstrap of ``rate(first) - rate(second)`` and the verdict on "first > second"."""
    require_range("confidence", confidence, 0.0, 1.0, low_inclusive=False, high_inclusive=False)
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    a = bootstrap_rates(_checked(first, first_groups), replicates, rng)
    b = bootstrap_rates(_checked(second, second_groups), replicates, rng)
    diff = a - b
    low, high = _interval(diff, confidence)
    first_arrays, second_arrays = _checked(first, first_groups), _checked(second, second_groups)
    point = float(
        np.mean([np.mean(g) for g in first_arrays]) - np.mean([np.mean(g) for g in second_arrays])
    )
    # Few trials: the bootstrap of 2 vs 2 all-alike trials is a point; the exact bound is not.
    exact_low, exact_high = mover(*_pooled(first_arrays), *_pooled(second_arrays), confidence)
    low, high = min(low, exact_low), max(high, exact_high)
    if low > 0:
        verdict = VERDICTS[0]
    elif high < 0:
        verdict = VERDICTS[1]
    else:
        verdict = VERDICTS[2]
    p_better = float(np.mean(diff > 0) + 0.5 * np.mean(diff == 0))
    return Comparison(first, second, point, low, high, p_better, verdict)


def mover(
    first_successes: int,
    first_trials: int,
    second_successes: int,
    second_trials: int,
    confidence: float = CONFIDENCE,
) -> tuple[float, float]:
    """Interval of the difference of two binomial rates (first minus second) by the method of
    variance estimates recovery (MOVER, Newcombe's construction) from the two exact
    Clopper-Pearson intervals: conservative where trials are few."""
    p1, p2 = first_successes / first_trials, second_successes / second_trials
    l1, u1 = clopper_pearson(first_successes, first_trials, confidence)
    l2, u2 = clopper_pearson(second_successes, second_trials, confidence)
    d = p1 - p2
    return (
        d - math.sqrt((p1 - l1) ** 2 + (u2 - p2) ** 2),
        d + math.sqrt((u1 - p1) ** 2 + (p2 - l2) ** 2),
    )


def order_verdict(
    groups_by_method: Mapping[str, Groups], order: Sequence[str] = PAPER_ORDER
) -> list[Comparison]:
    """One :class:`Comparison` per adjacent pair of ``order`` (a pair with a method missing
    from ``groups_by_method`` is left out)."""
    return [
        compare(first, groups_by_method[first], second, groups_by_method[second])
        for first, second in itertools.pairwise(order)
        if groups_by_method.get(first) and groups_by_method.get(second)
    ]


def order_summary(comparisons: Sequence[Comparison], order: Sequence[str] = PAPER_ORDER) -> str:
    """One line: does the data decide the paper's order?"""
    claim = " > ".join(m.removeprefix("DRQ-") for m in order)
    if len(comparisons) < len(order) - 1:
        return f"The paper's order {claim} cannot be judged: some methods have no results."
    verdicts = {c.verdict for c in comparisons}
    if verdicts == {VERDICTS[0]}:
        return f"The paper's order {claim} is supported: every adjacent pair is decided."
    if VERDICTS[1] in verdicts:
        return f"The paper's order {claim} is contradicted by at least one adjacent pair."
    return f"The data cannot decide the paper's order {claim}: some intervals overlap."
