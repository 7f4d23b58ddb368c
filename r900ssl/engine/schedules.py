"""Per-iteration learning-rate and weight-decay schedules (pure functions of the step).

MoCo v3 (Chen et al. 2021) and DINO (Caron et al. 2021) both warm the learning rate up linearly and then
decay it with a half-cosine, updated every iteration; DINO also raises the weight decay along a cosine
from 0.04 to 0.4 (``cosine_scheduler`` in its ``utils.py``).
"""

from __future__ import annotations

import math

from r900ssl.errors import ConfigError

SCHEDULES = ("cosine", "constant")


def lr_at(
    step: int,
    *,
    base_lr: float,
    max_steps: int,
    warmup_steps: int = 0,
    schedule: str = "cosine",
    min_lr: float = 0.0,
) -> float:
    """Learning rate of optimisation step ``step`` (0-based).

    Warm-up: ``base_lr * (step + 1) / warmup_steps`` for ``step < warmup_steps`` (so the first step
    already moves and the last warm-up step reaches ``base_lr``). Then ``constant`` keeps ``base_lr``;
    ``cosine`` follows ``min_lr + (base_lr - min_lr) * 0.5 * (1 + cos(pi * t))`` with
    ``t = (step - warmup_steps) / (max_steps - warmup_steps)`` going from 0 to 1.

    >>> lr_at(0, base_lr=1.0, max_steps=10, warmup_steps=2)
    0.5
    >>> lr_at(2, base_lr=1.0, max_steps=10, warmup_steps=2)
    1.0
    """
    if schedule not in SCHEDULES:
        raise ConfigError(f"unknown schedule {schedule!r}; choices: {', '.join(SCHEDULES)}")
    if step < warmup_steps:
        return base_lr * (step + 1) / warmup_steps
    if schedule == "constant":
        return base_lr
    span = max(1, max_steps - warmup_steps)
    t = min(1.0, (step - warmup_steps) / span)
    return min_lr + (base_lr - min_lr) * 0.5 * (1.0 + math.cos(math.pi * t))


def cosine_value(step: int, *, start: float, end: float | None, max_steps: int) -> float:
    """``start`` -> ``end`` along a half-cosine over ``max_steps`` (DINO's weight decay); constant if ``end`` is None.

    >>> round(cosine_value(0, start=0.04, end=0.4, max_steps=100), 6)
    0.04
    >>> round(cosine_value(100, start=0.04, end=0.4, max_steps=100), 6)
    0.4
    """
    if end is None:
        return start
    t = min(1.0, step / max(1, max_steps))
    return end + (start - end) * 0.5 * (1.0 + math.cos(math.pi * t))
