"""Exponential moving averages of weights: MoCo v3's momentum encoder, DINO's teacher, Diffusion Policy's
EMA model (and BC-GMM's, with ``use_ema``).

>>> import torch
>>> target, source = [torch.zeros(2)], [torch.ones(2)]
>>> ema_update(target, source, 0.9)
>>> target[0].tolist()
[0.10000000149011612, 0.10000000149011612]
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from r900ssl.errors import ConfigError


def ema_update(target: Sequence[torch.Tensor], source: Sequence[torch.Tensor], decay: float) -> None:
    """In place ``target <- decay * target + (1 - decay) * source`` for matching tensor lists.

    ``source`` is read, never written, and no gradient flows (one fused ``_foreach_lerp_``)."""
    if len(target) != len(source):
        raise ConfigError(f"EMA: {len(target)} target tensors vs {len(source)} source tensors")
    for i, (t, s) in enumerate(zip(target, source)):
        if t.shape != s.shape:
            raise ConfigError(f"EMA tensor {i}: shape {tuple(t.shape)} != source {tuple(s.shape)}")
    if not target:
        return
    with torch.no_grad():
        torch._foreach_lerp_(list(target), [s.detach() for s in source], 1.0 - decay)


def ema_update_module(shadow: nn.Module, model: nn.Module, decay: float) -> None:
    """:func:`ema_update` of ``shadow`` towards ``model`` for its trainable parameters; frozen parameters
    and buffers are copied as they are (Diffusion Policy's ``EMAModel.step``)."""
    params = list(zip(shadow.named_parameters(), model.parameters()))
    if len(params) != len(list(shadow.parameters())) or len(params) != len(list(model.parameters())):
        raise ConfigError("EMA: shadow and model have different numbers of parameters")
    for (name, s), p in params:
        if s.shape != p.shape:
            raise ConfigError(f"EMA parameter {name!r}: shape {tuple(s.shape)} != model {tuple(p.shape)}")
    trained = [(s, p) for (_, s), p in params if p.requires_grad]
    ema_update([s for s, _ in trained], [p for _, p in trained], decay)
    with torch.no_grad():
        for (_, s), p in params:
            if not p.requires_grad:
                s.copy_(p.detach())
        for s, b in zip(shadow.buffers(), model.buffers()):
            s.copy_(b)


def ema_decay(
    step: int,
    inv_gamma: float = 1.0,
    power: float = 0.75,
    min_value: float = 0.0,
    max_value: float = 0.9999,
    update_after_step: int = 0,
) -> float:
    """Decay of Diffusion Policy's ``EMAModel`` at its ``step``-th update (0-based).

    ``decay = clip(1 - (1 + n / inv_gamma) ** -power, min_value, max_value)`` with
    ``n = step - update_after_step - 1``; ``decay = 0`` (copy the weights) while ``n <= 0``. With
    ``power = 3/4`` the EMA's effective averaging window grows with training (Karras et al. 2023's
    power-function EMA; ``power = 2/3`` suits very long runs).
    """
    n = max(0, step - update_after_step - 1)
    if n <= 0:
        return 0.0
    value = 1.0 - (1.0 + n / inv_gamma) ** -power
    return max(min_value, min(value, max_value))
