"""Confidence intervals for the success rates in the report: the toolkit's one Wilson interval, so the
report and ``python -m r900ssl.evaluate`` always print the same numbers."""

from __future__ import annotations

from r900ssl.eval.metrics import wilson_interval

__all__ = ["wilson_interval"]
