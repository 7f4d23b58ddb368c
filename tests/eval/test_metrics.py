"""Wilson interval against its formula and known values; PE in env units."""

import math

import numpy as np
import pytest

from r900ssl.errors import R900Error
from r900ssl.eval.metrics import prediction_error, success_rate, wilson_interval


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


def test_prediction_error_is_mean_absolute_difference_per_dimension():
    target = np.zeros((4, 5))
    pred = np.tile([0.01, 0.0, 0.0, 0.1, 1.0], (4, 1))
    pe = prediction_error(pred, target, scale=np.full(5, 2.0))
    assert pe["pe"] == pytest.approx(1.11 / 5)
    assert pe["per_dim"] == pytest.approx({"x": 0.01, "y": 0.0, "z": 0.0, "yaw": 0.1, "gripper": 1.0})
    assert pe["pe_normalized"] == pytest.approx(2 * 1.11 / 5) and pe["n"] == 4
    with pytest.raises(R900Error, match="PE needs equal"):
        prediction_error(np.zeros((2, 5)), np.zeros((3, 5)))
