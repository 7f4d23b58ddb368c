"""Wilson interval against its formula and known values; Fisher exact test against hand-computed tables and
scipy; PE in env units."""

import math

import numpy as np
import pytest

from r900ssl.errors import R900Error
from r900ssl.eval.metrics import fisher_exact_p, seed_permutation_p, success_rate, wilson_interval
from r900ssl.policies.pe import prediction_error


def _wilson_by_hand(k, n, z=1.959963984540054):
    p = k / n
    centre = (p + z**2 / (2 * n)) / (1 + z**2 / n)
    half = z / (1 + z**2 / n) * math.sqrt(p * (1 - p) / n + z**2 / (4 * n**2))
    return centre - half, centre + half


@pytest.mark.parametrize("k,n", [(0, 20), (5, 20), (16, 20), (20, 20), (1, 1), (37, 100)])
def test_wilson_matches_the_formula(k, n):
    lo, hi = wilson_interval(k, n)
    ref_lo, ref_hi = _wilson_by_hand(k, n)
    assert lo == pytest.approx(max(0.0, ref_lo), abs=1e-12) and hi == pytest.approx(min(1.0, ref_hi), abs=1e-12)
    assert 0.0 <= lo <= k / n <= hi <= 1.0


def test_wilson_known_values_and_bad_input():
    # Brown, Cai & DasGupta (2001): 0 of 20 -> [0, 0.161]; 16 of 20 -> [0.584, 0.919]
    assert wilson_interval(0, 20) == pytest.approx((0.0, 0.1611), abs=1e-4)
    assert wilson_interval(16, 20) == pytest.approx((0.5840, 0.9193), abs=1e-4)
    lo99, hi99 = wilson_interval(16, 20, confidence=0.99)
    assert lo99 < 0.5840 and hi99 > 0.9193
    with pytest.raises(R900Error, match="success count 3 of 2 trials"):
        wilson_interval(3, 2)
    assert success_rate(5, 20)["rate"] == 0.25


def test_fisher_exact_matches_tables_computed_by_hand():
    # 3/4 vs 1/4: the table [[3, 1], [1, 3]]; with its margins (4, 4 | 4, 4) the top-left count x has
    # weight C(4, x) C(4, 4 - x) = 1, 16, 36, 16, 1 for x = 0..4, out of C(8, 4) = 70. Observed x = 3
    # (weight 16): the tables no more probable are x = 0, 1, 3, 4, so p = (1 + 16 + 16 + 1) / 70.
    assert fisher_exact_p(3, 4, 1, 4) == pytest.approx(34 / 70, abs=1e-15)
    # Fisher's tea tasting, all four cups right: [[4, 0], [0, 4]] -> x = 0 or 4, p = 2 / 70.
    assert fisher_exact_p(4, 4, 0, 4) == pytest.approx(2 / 70, abs=1e-15)
    # 12/50 vs 0/50: [[12, 38], [0, 50]]; the tables no more probable are x = 12 and x = 0 (equal weight).
    by_hand = 2 * math.comb(50, 12) / math.comb(100, 12)
    assert fisher_exact_p(12, 50, 0, 50) == pytest.approx(by_hand, rel=1e-12)
    assert round(fisher_exact_p(12, 50, 0, 50), 4) == 0.0002
    # Equal rates and equal counts are as probable as can be; the test is symmetric in the two rates.
    assert fisher_exact_p(0, 20, 0, 20) == 1.0 and fisher_exact_p(5, 20, 5, 20) == 1.0
    assert fisher_exact_p(8, 20, 2, 20) == fisher_exact_p(2, 20, 8, 20)
    with pytest.raises(R900Error, match="success count 21 of 20 trials"):
        fisher_exact_p(21, 20, 0, 20)
    with pytest.raises(R900Error, match="success count 0 of 0 trials"):
        fisher_exact_p(1, 5, 0, 0)


def test_seed_permutation_p_counts_the_splits_as_the_definition_does():
    from fractions import Fraction as F
    from itertools import permutations

    # Three seeds against three, fully separated: of the C(6, 3) = 20 splits only the observed one and
    # its mirror image are as far apart, so p = 2 / 20; five against five: 2 / C(10, 5) = 2 / 252.
    assert seed_permutation_p([F(3, 10)] * 3, [F(3, 10)] * 3) == 1.0  # equal rates: every split is as far apart
    assert seed_permutation_p([F(9, 50), F(8, 50), F(7, 50)], [F(1, 50), F(2, 50), F(3, 50)]) == 2 / 20
    assert seed_permutation_p([0.5, 0.6, 0.7, 0.8, 0.9], [0.1, 0.2, 0.3, 0.4, 0.45]) == 2 / 252

    def by_definition(a, b):  # every ordering of the pooled rates, first len(a) to one side
        pooled, observed = a + b, abs(sum(a) / len(a) - sum(b) / len(b))
        orders = list(permutations(pooled))
        gaps = [abs(sum(o[: len(a)]) / len(a) - sum(o[len(a) :]) / len(b)) for o in orders]
        return F(sum(g >= observed for g in gaps), len(orders))

    cases = [
        ([F(18, 50), F(16, 50), F(3, 50)], [F(5, 50), F(11, 50), F(0, 50)]),  # cpu_table4's spatial rows
        ([F(1, 4), F(3, 4)], [F(0, 4), F(1, 4), F(2, 4)]),
        ([F(2, 20), F(2, 20)], [F(2, 20), F(1, 20)]),
    ]
    for a, b in cases:
        assert seed_permutation_p(a, b) == pytest.approx(float(by_definition(a, b)), abs=1e-15)
        assert seed_permutation_p(a, b) == seed_permutation_p(b, a)
    assert seed_permutation_p(*cases[0]) == pytest.approx(0.3)
    with pytest.raises(R900Error, match=r"^success rates must lie in \[0, 1\]; found \[1.5, 0.0\]$"):
        seed_permutation_p([1.5], [0.0])
    with pytest.raises(R900Error, match="needs rates on both sides; found 2 and 0"):
        seed_permutation_p([0.1, 0.2], [])
    with pytest.raises(R900Error, match="^12 against 12 seeds is 2,704,156 splits, more than the 1,000,000"):
        seed_permutation_p([0.1] * 12, [0.2] * 12)


def test_fisher_exact_matches_scipy():
    stats = pytest.importorskip("scipy.stats")
    tables = [(8, 20, 2, 20), (12, 50, 0, 50), (5, 20, 3, 20), (0, 20, 0, 20), (20, 20, 0, 20), (3, 7, 9, 11),
              (1, 1, 0, 30), (17, 40, 30, 45), (0, 5, 5, 5)]  # fmt: skip
    for ka, na, kb, nb in tables:
        ref = stats.fisher_exact([[ka, na - ka], [kb, nb - kb]], alternative="two-sided").pvalue
        assert fisher_exact_p(ka, na, kb, nb) == pytest.approx(ref, rel=1e-9, abs=1e-15), (ka, na, kb, nb)


def test_prediction_error_is_mean_absolute_difference_per_dimension():
    target = np.zeros((4, 5))
    pred = np.tile([0.01, 0.0, 0.0, 0.1, 1.0], (4, 1))
    pe = prediction_error(pred, target, scale=np.full(5, 2.0))
    assert pe["pe"] == pytest.approx(1.11 / 5)
    assert pe["per_dim"] == pytest.approx({"x": 0.01, "y": 0.0, "z": 0.0, "yaw": 0.1, "gripper": 1.0})
    assert pe["pe_normalized"] == pytest.approx(2 * 1.11 / 5) and pe["n"] == 4
    with pytest.raises(R900Error, match="PE needs equal"):
        prediction_error(np.zeros((2, 5)), np.zeros((3, 5)))
