"""Evaluation metrics of R900 Sec. IV-C, as pure functions.

- PE, the prediction error, is computed where policies are: :mod:`r900ssl.policies.pe` (a policy is
  validated on held-out demonstrations while it trains).
- Success rates with the 95 % Wilson score interval (Wilson 1927): with 20 trials a rate of 0.8 has
  the interval [0.58, 0.92], which is why rates are never reported bare.
- Two success rates compared with the two-sided Fisher exact test (:func:`fisher_exact_p`): with 20
  trials each, 8/20 against 2/20 gives p = 0.065, not a significant difference at alpha 0.05.
- Two policies trained with several seeds each, compared over their training seeds
  (:func:`seed_permutation_p`): the rollouts of one trained policy say nothing about how far another
  training of it would land, so rows replicated over seeds are tested on their per-seed rates.

>>> lo, hi = wilson_interval(16, 20)
>>> round(lo, 3), round(hi, 3)
(0.584, 0.919)
"""

from __future__ import annotations

import math
from fractions import Fraction
from itertools import combinations
from statistics import NormalDist

from r900ssl.errors import R900Error


def wilson_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion ``successes / trials``.

    ``centre = (p + z^2/2n) / (1 + z^2/n)``, ``half = z / (1 + z^2/n) * sqrt(p(1-p)/n + z^2/4n^2)``,
    ``z`` the two-sided normal quantile of ``confidence`` (1.96 for 95 %).
    """
    if trials <= 0 or not 0 <= successes <= trials:
        raise R900Error(
            f"success count {successes} of {trials} trials is not a valid proportion; expected 0 <= k <= n, n > 0"
        )
    if not 0.0 < confidence < 1.0:
        raise R900Error(f"confidence must be in (0, 1); found {confidence}")
    z = NormalDist().inv_cdf(0.5 + confidence / 2)
    n, p = trials, successes / trials
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def fisher_exact_p(successes_a: int, trials_a: int, successes_b: int, trials_b: int) -> float:
    """Two-sided Fisher exact test p-value: are the success rates ``successes_a / trials_a`` and
    ``successes_b / trials_b`` different?

    The 2x2 table is ``[[successes_a, trials_a - successes_a], [successes_b, trials_b - successes_b]]``.
    With its margins fixed, the count in the top-left cell is hypergeometric,
    ``P(x) = C(trials_a, x) C(trials_b, k - x) / C(n, k)`` (``k`` all successes, ``n`` all trials), and the
    two-sided p-value is the sum of ``P(x)`` over every ``x`` no more probable than the observed one (as
    ``scipy.stats.fisher_exact``). The numerators are compared as exact integers, so tables of equal
    probability are never split by rounding.
    """
    for k, n in ((successes_a, trials_a), (successes_b, trials_b)):
        if n <= 0 or not 0 <= k <= n:
            raise R900Error(
                f"success count {k} of {n} trials is not a valid proportion; expected 0 <= k <= n, n > 0"
            )
    total, successes = trials_a + trials_b, successes_a + successes_b

    def weight(x: int) -> int:  # C(n, k) x P(x): an integer
        return math.comb(trials_a, x) * math.comb(trials_b, successes - x)

    observed = weight(successes_a)
    low, high = max(0, successes - trials_b), min(trials_a, successes)
    tail = sum(w for w in (weight(x) for x in range(low, high + 1)) if w <= observed)
    return min(1.0, tail / math.comb(total, successes))


MAX_PERMUTATIONS = 1_000_000  # splits an exact permutation test enumerates (20 seeds against 20: 1.4e11)


def seed_permutation_p(rates_a: list[Fraction | float], rates_b: list[Fraction | float]) -> float:
    """Two-sided exact permutation test: do two rows' per-seed success rates differ?

    The statistic is the difference of the two mean rates. Under the null hypothesis the training
    seeds' rates are exchangeable between the rows, so the p-value is the share of all
    ``C(n_a + n_b, n_a)`` splits of the pooled rates into groups of the two sizes whose absolute
    difference of means is at least the observed one. Rates given as :class:`~fractions.Fraction`
    (successes / trials) are compared exactly. The smallest p it can give is ``2 / C(n_a + n_b, n_a)``
    for two separated groups: 0.1 for three seeds against three, 0.0079 for five against five.

    >>> from fractions import Fraction as F
    >>> seed_permutation_p([F(18, 50), F(16, 50), F(3, 50)], [F(5, 50), F(11, 50), F(0, 50)])
    0.3
    """
    a, b = [Fraction(r) for r in rates_a], [Fraction(r) for r in rates_b]
    if not a or not b:
        raise R900Error(f"a permutation test needs rates on both sides; found {len(a)} and {len(b)}")
    if any(not 0 <= r <= 1 for r in a + b):
        raise R900Error(f"success rates must lie in [0, 1]; found {[float(r) for r in a + b]}")
    pooled, n_a = a + b, len(a)
    if math.comb(len(pooled), n_a) > MAX_PERMUTATIONS:
        raise R900Error(
            f"{len(a)} against {len(b)} seeds is {math.comb(len(pooled), n_a):,} splits, more than the "
            f"{MAX_PERMUTATIONS:,} an exact test enumerates"
        )
    total = sum(pooled)

    def gap(sum_a: Fraction) -> Fraction:
        return abs(sum_a / n_a - (total - sum_a) / len(b))

    observed = gap(sum(a))
    splits = [sum(group) for group in combinations(pooled, n_a)]
    return sum(gap(s) >= observed for s in splits) / len(splits)


def format_p(p: float) -> str:
    """``= 0.31``, ``= 0.0002``, ``< 0.0001``: two decimals down to 0.1, then four."""
    if p < 1e-4:
        return "< 0.0001"
    return f"= {p:.2f}" if p >= 0.1 else f"= {p:.4f}"


def success_rate(successes: int, trials: int) -> dict[str, float | int]:
    """``{"rate", "ci_low", "ci_high", "successes", "trials"}`` with the 95 % Wilson interval."""
    lo, hi = wilson_interval(successes, trials)
    return {
        "rate": successes / trials,
        "ci_low": lo,
        "ci_high": hi,
        "successes": int(successes),
        "trials": int(trials),
    }
