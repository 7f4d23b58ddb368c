"""Confidence intervals for the success rates in the report.

The policy engineer's :mod:`r900ssl.eval` owns the toolkit's metrics; when it provides
``wilson_interval`` the report uses that one, so the report and ``python -m r900ssl.evaluate``
always print the same interval. :func:`wilson_interval_local` is the same formula, kept here so the
report also works (and is tested) on its own.
"""

from __future__ import annotations

import math

from r900ssl.errors import R900Error


def wilson_interval_local(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval for a binomial proportion (Wilson 1927; Brown, Cai & DasGupta 2001).

    centre = (p + z^2 / 2n) / (1 + z^2 / n),  half = z / (1 + z^2 / n) * sqrt(p (1 - p) / n + z^2 / 4n^2)
    """
    if trials <= 0 or not 0 <= successes <= trials:
        raise R900Error(f"success count {successes} of {trials} trials is not a valid proportion")
    p = successes / trials
    denom = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials))
    return max(0.0, centre - half), min(1.0, centre + half)


def wilson_interval(successes: int, trials: int) -> tuple[float, float]:
    """The 95 % Wilson interval, from :mod:`r900ssl.eval` when it has one, else the local formula."""
    try:
        from r900ssl.eval.metrics import wilson_interval as eval_wilson  # type: ignore[attr-defined]
    except ImportError:
        return wilson_interval_local(successes, trials)
    lo, hi = eval_wilson(successes, trials)[:2]
    return float(lo), float(hi)
