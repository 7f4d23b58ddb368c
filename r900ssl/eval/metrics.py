"""Evaluation metrics of R900 Sec. IV-C, as pure functions.

- PE, the prediction error: "the mean absolute difference between predicted actions and ground truth"
  (paper Sec. IV-C). Here in env units: metres for x, y, z, radians for yaw and the gripper opening
  (1 open, 0 closed), averaged over every step and all five dimensions; per-dimension values too.
  The paper does not state its units; :func:`prediction_error` also reports PE in the policy's
  normalised units (each dimension's training range mapped to [-1, 1]) when given the normaliser.
- Success rates with the 95 % Wilson score interval (Wilson 1927): with 20 trials a rate of 0.8 has
  the interval [0.58, 0.92], which is why rates are never reported bare.

>>> lo, hi = wilson_interval(16, 20)
>>> round(lo, 3), round(hi, 3)
(0.584, 0.919)
"""

from __future__ import annotations

import math
from statistics import NormalDist

import numpy as np

from r900ssl.errors import R900Error
from r900ssl.spec import ACTION_DIM, ACTION_NAMES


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


def prediction_error(predicted: np.ndarray, target: np.ndarray, scale: np.ndarray | None = None) -> dict:
    """PE = mean |predicted - target| over all rows and the 5 action dimensions (env units).

    Returns ``{"pe": float, "per_dim": {"x": .., "y": .., "z": .., "yaw": .., "gripper": ..}, "n": rows}``
    and, when ``scale`` (the normaliser's per-dimension scale, env -> normalised) is given, ``"pe_normalized"``.
    2-D arrays of another width (another robot's actions) name their dimensions ``a0``, ``a1``, ...
    """
    width = np.shape(target)[-1] if np.ndim(target) == 2 else ACTION_DIM
    predicted = np.asarray(predicted, dtype=np.float64).reshape(-1, width)
    target = np.asarray(target, dtype=np.float64).reshape(-1, width)
    names = ACTION_NAMES if width == ACTION_DIM else tuple(f"a{i}" for i in range(width))
    if predicted.shape != target.shape or predicted.shape[0] == 0:
        raise R900Error(f"PE needs equal, non-empty (n, {width}) arrays; found {predicted.shape} and {target.shape}")
    err = np.abs(predicted - target)
    out = {
        "pe": float(err.mean()),
        "per_dim": {name: float(v) for name, v in zip(names, err.mean(0))},
        "n": int(err.shape[0]),
        "units": "env units: metres (x, y, z), radians (yaw), opening 0..1 (gripper)"
        if width == ACTION_DIM else "the dataset's action units",
    }
    if scale is not None:
        out["pe_normalized"] = float((err * np.asarray(scale, dtype=np.float64).reshape(1, -1)).mean())
    return out
