"""Cost-effectiveness of data collection (paper Tab. I) and of GPU training (Tab. VII).

Tab. I prices robot time per 100 successful episodes::

    hours   = robot_seconds_total / n_successful * 100 / 3600
    cost    = hours * (hardware $/h  +  inference $/h [policy-driven collection only]
                       +  labour $/h [human demonstrations only])

with the paper's rates as defaults (``r900ssl/configs/cost/default.yaml``): hardware (UR10e electricity)
$0.06/h, GPU inference (RTX 3070) $0.04/h, labour $25/h. Components are kept unrounded and the total
is their exact sum; only the printed table rounds to cents.

The paper's rows reproduce to the cent, except pi_5 (10.7 h): the formula gives 0.64 / 0.43 / 1.07
while the paper prints 0.64 / 0.42 / 1.08. No time that rounds to 10.7 h gives all three printed
values at once (``test_cost.py`` checks this), so that row holds a rounding slip in the paper, not a
different formula.

Tab. VII's GPU cost is ``gpu_hours * $/GPU-hour`` ($3 default): 750 A100-hours -> $2250.

>>> row = collection_cost("pi_6", 5.3, CostRates(), policy_inference=True)
>>> round(row.hardware, 2), round(row.inference, 2), round(row.total, 2)
(0.32, 0.21, 0.53)
>>> gpu_cost(750)
2250.0
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass

from r900ssl.errors import ConfigError, DataError

SECONDS_PER_HOUR = 3600.0


def _nonneg(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a non-negative number; found {value!r}") from None
    if not math.isfinite(v) or v < 0:
        raise ConfigError(f"{name} must be a non-negative number; found {value!r}")
    return v


@dataclass(frozen=True)
class CostRates:
    """Hourly rates in USD (paper Sec. V-B, Tab. I)."""

    hardware_usd_per_h: float = 0.06  # robot electricity
    inference_usd_per_h: float = 0.04  # GPU running the data-collection policy
    labour_usd_per_h: float = 25.0  # a human demonstrator
    gpu_usd_per_h: float = 3.0  # training GPU (Tab. VII, A100 at typical cloud prices)

    def __post_init__(self):
        for key, value in asdict(self).items():
            _nonneg(f"cost.{key}", value)

    @classmethod
    def from_config(cls, cfg: Mapping | None) -> CostRates:
        cfg = dict(cfg or {})
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(cfg) - known)
        if unknown:
            raise ConfigError(f"unknown cost rate {unknown[0]!r}; choices: {', '.join(sorted(known))}")
        return cls(**{k: _nonneg(f"cost.{k}", v) for k, v in cfg.items()})


@dataclass(frozen=True)
class CostRow:
    """One row of Tab. I: hours per ``per`` successful episodes and its price, unrounded."""

    method: str
    hours: float
    hardware: float
    inference: float
    labour: float

    @property
    def total(self) -> float:
        return self.hardware + self.inference + self.labour


def hours_per_successes(robot_seconds: float, n_successful: int, per: int = 100) -> float:
    """Robot hours needed for ``per`` successful episodes at the measured rate. ``inf`` if none succeeded."""
    robot_seconds = _nonneg("robot_seconds", robot_seconds)
    if n_successful < 0:
        raise DataError(f"n_successful must be >= 0; found {n_successful}")
    if n_successful == 0:
        return math.inf
    return robot_seconds / n_successful * per / SECONDS_PER_HOUR


def collection_cost(
    method: str,
    hours: float,
    rates: CostRates,
    policy_inference: bool = False,
    human_labour: bool = False,
) -> CostRow:
    """Price ``hours`` of collection. ``policy_inference``: a learned policy drives the arm (GPU);
    ``human_labour``: a person demonstrates. Random actions need neither."""
    hours = _nonneg("hours", hours) if not math.isinf(hours) else hours
    return CostRow(
        method=method,
        hours=hours,
        hardware=hours * rates.hardware_usd_per_h,
        inference=hours * rates.inference_usd_per_h if policy_inference else 0.0,
        labour=hours * rates.labour_usd_per_h if human_labour else 0.0,
    )


def gpu_cost(gpu_hours: float, usd_per_gpu_hour: float = 3.0) -> float:
    """Tab. VII: training cost in USD."""
    return _nonneg("gpu_hours", gpu_hours) * _nonneg("usd_per_gpu_hour", usd_per_gpu_hour)


def _money(x: float) -> str:
    return "n/a" if math.isinf(x) or math.isnan(x) else f"{x:.2f}"


def cost_table_markdown(rows: Iterable[CostRow], per: int = 100) -> str:
    """Tab. I as Markdown (rounded to 0.1 h and to cents for display only)."""
    lines = [
        f"| Method | Time (h / {per} successes) | Hardware ($) | Inference ($) | Human labour ($) | Total ($) |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        hours = "n/a" if math.isinf(r.hours) else f"{r.hours:.1f}"
        lines.append(
            f"| {r.method} | {hours} | {_money(r.hardware)} | {_money(r.inference)} | "
            f"{_money(r.labour)} | {_money(r.total)} |"
        )
    return "\n".join(lines) + "\n"
