"""Bootstrap statistics of the grasp benchmark on synthetic data whose answer is known."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from benchmarks.grasp.stats import (
    PAPER_ORDER,
    VERDICTS,
    bootstrap_rates,
    clopper_pearson,
    compare,
    estimate,
    order_summary,
    order_verdict,
)


def trials(rates: list[float], n: int = 20) -> list[list[int]]:
    """Per-seed outcomes with exactly round(rate * n) successes each."""
    return [[1] * round(r * n) + [0] * (n - round(r * n)) for r in rates]


def test_estimate_is_the_mean_of_seed_rates_and_is_reproducible() -> None:
    data = trials([0.8, 0.6, 0.7])
    a, b = estimate(data), estimate(data)
    assert a == b  # fixed RNG: the same report twice
    assert a.rate == pytest.approx(0.7) and (a.seeds, a.trials) == (3, 60)
    assert a.low < 0.7 < a.high and 0.0 <= a.low and a.high <= 1.0
    assert a.cell() == f"70% [{100 * a.low:.0f}, {100 * a.high:.0f}]"


def test_seed_spread_widens_the_interval() -> None:
    """Resampling seeds counts the spread between training runs, not only the trials."""
    steady = estimate(trials([0.5, 0.5, 0.5]))
    spread = estimate(trials([0.0, 0.5, 1.0]))
    assert spread.rate == pytest.approx(steady.rate)
    assert (spread.high - spread.low) > 1.5 * (steady.high - steady.low)


def test_all_or_nothing_gets_the_exact_binomial_interval() -> None:
    """Resampling all-alike trials gives a point; the exact (Clopper-Pearson) bound does not:
    0 of 2 is [0, 84%], 40 of 40 is [91, 100%], 0 of 20 is [0, 17%]."""
    assert estimate([[0, 0]]).cell() == "0% [0, 84]"
    assert estimate([[0]]).cell() == "0% [0, 98]"
    assert estimate(trials([1.0, 1.0])).cell() == "100% [91, 100]"
    assert estimate(trials([0.0])).cell() == "0% [0, 17]"
    assert clopper_pearson(0, 2)[1] == pytest.approx(1 - 0.025**0.5)
    low, high = clopper_pearson(5, 10)
    assert low < 0.5 < high and high - 0.5 == pytest.approx(0.5 - low)


def test_few_trials_do_not_decide_a_pair() -> None:
    """2 of 2 against 0 of 2 always differ by 100 points in the bootstrap, yet prove nothing."""
    pair = compare("A", [[1, 1]], "B", [[0, 0]])
    assert pair.difference == pytest.approx(1.0) and pair.low < 0 < pair.high
    assert pair.verdict.startswith("undecided")
    assert compare("A", [[0, 0]], "B", [[0]]).verdict.startswith("undecided")


def test_a_clear_gap_decides_and_equal_rates_stay_undecided() -> None:
    high, low = trials([0.9, 0.85, 0.95]), trials([0.2, 0.1, 0.15])
    win = compare("A", high, "B", low)
    assert win.verdict == "supported" and win.low > 0 and win.p_first_better == 1.0
    assert win.difference == pytest.approx(0.75)
    loss = compare("B", low, "A", high)
    assert loss.verdict == "contradicted" and loss.high < 0 and loss.p_first_better == 0.0
    same = compare("A", trials([0.5, 0.55, 0.45]), "B", trials([0.5, 0.45, 0.55]))
    assert same.verdict == VERDICTS[2] == "undecided: the intervals overlap"
    assert same.low < 0 < same.high and 0.3 < same.p_first_better < 0.7
    assert "A > B: undecided: the intervals overlap (difference +0 points" in same.sentence()


def test_two_seeds_of_a_noisy_method_do_not_decide() -> None:
    """The committed cpu sweep's case: CMA 25 +- 25% (0% and 50%) against EF 22%."""
    cma, ef = trials([0.0, 0.5]), trials([0.0, 0.45])
    assert compare("DRQ-CMA", cma, "DRQ-EF", ef).verdict.startswith("undecided")


def test_order_verdict_walks_adjacent_pairs() -> None:
    data = {
        "DRQ-CMA": trials([0.9, 0.9, 0.9]),
        "DRQ-EF": trials([0.5, 0.5, 0.5]),
        "DRQ-LF": trials([0.5, 0.55, 0.45]),
        "DRQ-SO": trials([0.8, 0.8, 0.8]),
    }
    pairs = order_verdict(data)
    assert [(c.first, c.second) for c in pairs] == list(itertools.pairwise(PAPER_ORDER))
    assert [c.verdict for c in pairs] == ["supported", VERDICTS[2], "contradicted"]
    assert "contradicted" in order_summary(pairs)
    data["DRQ-SO"] = trials([0.0, 0.0, 0.0])
    data["DRQ-LF"] = trials([0.3, 0.3, 0.3])
    assert "is supported" in order_summary(order_verdict(data))
    del data["DRQ-LF"]
    assert "cannot be judged" in order_summary(order_verdict(data))


def test_interval_coverage_is_at_least_nominal() -> None:
    """Repeated experiments (4 seeds x 20 trials, each seed's true rate drawn around 0.5):
    the 95% interval holds the true mean rate in >= ~90% of them. The two-level bootstrap is
    known to be conservative, so no upper limit tighter than 100% is asserted beyond sanity."""
    rng = np.random.default_rng(1)
    hits, runs = 0, 200
    for _ in range(runs):
        seed_rates = np.clip(rng.normal(0.5, 0.1, 4), 0, 1)
        data = [rng.random(20) < p for p in seed_rates]
        est = estimate([d.astype(int) for d in data], replicates=1000)
        hits += est.low <= 0.5 <= est.high
    assert 0.88 <= hits / runs <= 1.0


def test_bad_input_is_refused_naming_it() -> None:
    with pytest.raises(ValueError, match="groups must hold at least one seed"):
        bootstrap_rates([])
    with pytest.raises(ValueError, match=r"groups\[0\] must hold trial outcomes 0 or 1"):
        estimate([[0.5, 1]])
    with pytest.raises(ValueError, match=r"confidence must be in \(0.0, 1.0\)"):
        estimate([[1]], confidence=1.0)
