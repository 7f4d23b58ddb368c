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
        """One update of every parameter with a gradient, with ``torch._foreach_*`` kernels over each
        group's tensors (a few launches a group instead of about ten per parameter)."""
        loss = None
        if closure is not None:
            with torch.enable_grad():
                loss = closure()
        for group in self.param_groups:
            params = [p for p in group["params"] if p.grad is not None]
            if not params:
                continue
            exclude = group.get("lars_exclude", False)
            adapt = [i for i, p in enumerate(params) if p.ndim > 1 and not exclude]
            updates = [p.grad for p in params]
            if adapt:
                weights = [params[i] for i in adapt]
                adapted = torch._foreach_add(
                    [updates[i] for i in adapt], weights, alpha=group["weight_decay"]
                )
                param_norm = torch.stack(torch._foreach_norm(weights))
                update_norm = torch.stack(torch._foreach_norm(adapted))
                trust = torch.where(
                    (param_norm > 0) & (update_norm > 0),
                    group["trust_coefficient"] * param_norm / update_norm,
                    torch.ones_like(param_norm),
                )
                torch._foreach_mul_(adapted, list(trust.unbind(0)))
                for i, u in zip(adapt, adapted):
                    updates[i] = u
            mus = []
            for p in params:
                state = self.state[p]
                if "mu" not in state:
                    state["mu"] = torch.zeros_like(p)
                mus.append(state["mu"])
            torch._foreach_mul_(mus, group["momentum"])
            torch._foreach_add_(mus, updates)
            torch._foreach_add_(params, mus, alpha=-group["lr"])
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
