"""Optimisers: AdamW / Adam / SGD from torch and LARS as MoCo v3 and SimCLR use it.

LARS (You et al. 2017), in the form of MoCo v3's ``moco/optimizer.py``: for a parameter with more than
one dimension (weights, not biases or norm gains), the update ``g + wd * w`` is scaled by the trust ratio
``eta * ||w|| / ||g + wd * w||`` (1 where either norm is 0); biases and norm parameters get neither weight
decay nor adaptation. Then heavy-ball momentum ``mu = m * mu + update`` and ``w -= lr * mu``.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import torch
from torch.optim import Optimizer

from r900ssl.errors import ConfigError

OPTIMIZERS = ("adamw", "adam", "lars", "sgd")


class LARS(Optimizer):
    """Layer-wise adaptive rate scaling; ``lars_exclude`` in a param group skips adaptation for it all."""

    def __init__(
        self,
        params: Iterable[Any],
        lr: float = 0.0,
        weight_decay: float = 0.0,
        momentum: float = 0.9,
        trust_coefficient: float = 0.001,
    ):
        defaults = {
            "lr": lr,
            "weight_decay": weight_decay,
            "momentum": momentum,
            "trust_coefficient": trust_coefficient,
        }
        super().__init__(params, defaults)

    @torch.no_grad()
    def step(self, closure=None):  # type: ignore[override]
        loss = None
        if closure is not None:
            with torch.enable_grad():
                loss = closure()
        for group in self.param_groups:
            for p in group["params"]:
                if p.grad is None:
                    continue
                update = p.grad
                if p.ndim > 1 and not group.get("lars_exclude", False):
                    update = update.add(p, alpha=group["weight_decay"])
                    param_norm = torch.linalg.vector_norm(p)
                    update_norm = torch.linalg.vector_norm(update)
                    one = torch.ones_like(param_norm)
                    trust = torch.where(
                        (param_norm > 0) & (update_norm > 0),
                        group["trust_coefficient"] * param_norm / update_norm,
                        one,
                    )
                    update = update.mul(trust)
                state = self.state[p]
                if "mu" not in state:
                    state["mu"] = torch.zeros_like(p)
                mu = state["mu"]
                mu.mul_(group["momentum"]).add_(update)
                p.add_(mu, alpha=-group["lr"])
        return loss


def build_optimizer(
    name: str,
    param_groups: list[dict],
    *,
    lr: float,
    betas: tuple[float, float] = (0.9, 0.999),
    momentum: float = 0.9,
    fused: bool = False,
) -> Optimizer:
    """The optimiser ``name`` over ``param_groups`` (each group carries its own ``weight_decay``)."""
    groups = [g for g in param_groups if len(list(g["params"])) > 0]
    if not groups:
        raise ConfigError("the module has no trainable parameters (all frozen?)")
    betas = (float(betas[0]), float(betas[1]))
    extra = {"fused": True} if fused else {}
    if name == "adamw":
        return torch.optim.AdamW(groups, lr=lr, betas=betas, **extra)
    if name == "adam":
        return torch.optim.Adam(groups, lr=lr, betas=betas, **extra)
    if name == "sgd":
        return torch.optim.SGD(groups, lr=lr, momentum=momentum)
    if name == "lars":
        return LARS(groups, lr=lr, momentum=momentum)
    raise ConfigError(f"unknown optimizer {name!r}; choices: {', '.join(OPTIMIZERS)}")
