"""Success rates with confidence intervals, and whether the data decide the paper's order.

A method's trials come in groups, one per training seed (the scripted baseline: one group). The
success rate is the mean of the per-seed rates; its 95% interval is a hierarchical bootstrap:
each replicate resamples the seeds with replacement and then, within each drawn seed, its
trials with replacement (trial outcomes are 0/1, so a seed's resampled rate is an exact
Binomial(n, p) / n draw). Resampling seeds is what makes two seeds honest: the spread between
training runs, not only the trial count, sets the width.

Two methods are compared by the bootstrap of the difference of their rates (independent
replicates of each): its 95% interval and the probability that the first beats the second
(the share of replicates with a positive difference, ties counted half). A pair of the paper's
order (CMA > EF > LF > SO) is ``supported`` when the difference's interval lies above 0,
``contradicted`` when it lies below 0, else ``undecided: the intervals overlap``. The RNG is
fixed, so the same results give the same report.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from tactile_core.validation import require_int_range, require_range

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
    """The bootstrap interval (``CONFIDENCE``)."""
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
    """Success rate of grouped trials with its hierarchical-bootstrap interval."""
    require_range("confidence", confidence, 0.0, 1.0, low_inclusive=False, high_inclusive=False)
    arrays = _checked("groups", groups)
    low, high = _interval(bootstrap_rates(arrays, replicates, rng), confidence)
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
    point = float(
        np.mean([np.mean(g) for g in _checked(first, first_groups)])
        - np.mean([np.mean(g) for g in _checked(second, second_groups)])
    )
    if low > 0:
        verdict = VERDICTS[0]
    elif high < 0:
        verdict = VERDICTS[1]
    else:
        verdict = VERDICTS[2]
    p_better = float(np.mean(diff > 0) + 0.5 * np.mean(diff == 0))
    return Comparison(first, second, point, low, high, p_better, verdict)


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
