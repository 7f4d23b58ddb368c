"""The one EMA helper: tensor lists (MoCo v3, DINO) and modules (Diffusion Policy)."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from r900ssl.engine.ema import ema_update, ema_update_module
from r900ssl.errors import ConfigError


def test_ema_update_math():
    target = [torch.ones(3), torch.zeros(2, 2)]
    source = [torch.full((3,), 3.0, requires_grad=True), torch.ones(2, 2)]
    ema_update(target, source, 0.9)
    assert target[0].tolist() == pytest.approx([0.9 + 0.3] * 3)
    assert target[1].flatten().tolist() == pytest.approx([0.1] * 4)
    assert source[0].tolist() == [3.0] * 3
    ema_update(target, source, 1.0)  # decay 1 keeps the target
    assert target[1].flatten().tolist() == pytest.approx([0.1] * 4)
    ema_update(target, source, 0.0)  # decay 0 copies the source
    assert target[0].tolist() == [3.0] * 3
    with pytest.raises(ConfigError, match="2 target tensors vs 1"):
        ema_update(target, source[:1], 0.5)
    with pytest.raises(ConfigError, match="shape"):
        ema_update([torch.zeros(2)], [torch.zeros(3)], 0.5)


def test_ema_update_module_averages_trained_and_copies_frozen_and_buffers():
    def net():
        return nn.Sequential(nn.Linear(2, 2), nn.BatchNorm1d(2))

    shadow, model = net(), net()
    for p in shadow.parameters():
        p.data.fill_(3.0)
    for p in model.parameters():
        p.data.fill_(1.0)
    model[1].weight.requires_grad_(False)
    model[1].running_mean.fill_(5.0)
    ema_update_module(shadow, model, 0.25)
    assert torch.allclose(shadow[0].weight, torch.full((2, 2), 0.25 * 3 + 0.75 * 1))
    assert torch.equal(shadow[1].weight, torch.ones(2))  # frozen: copied
    assert torch.equal(shadow[1].running_mean, torch.full((2,), 5.0))
    with pytest.raises(ConfigError, match="shape"):
        ema_update_module(nn.Linear(2, 3), nn.Linear(2, 2), 0.5)
