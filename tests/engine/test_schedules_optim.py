import math

import pytest
import torch
from torch import nn

from r900ssl.engine.optim import LARS, build_optimizer
from r900ssl.engine.schedules import cosine_value, lr_at
from r900ssl.errors import ConfigError


def test_warmup_then_cosine_matches_the_formula():
    base, mn, warm, total = 0.5, 0.01, 10, 110
    lrs = [lr_at(s, base_lr=base, max_steps=total, warmup_steps=warm, min_lr=mn) for s in range(total)]
    assert lrs[:warm] == pytest.approx([base * (s + 1) / warm for s in range(warm)])
    for s in range(warm, total):
        t = (s - warm) / (total - warm)
        assert lrs[s] == pytest.approx(mn + (base - mn) * 0.5 * (1 + math.cos(math.pi * t)))
    assert lrs[warm] == pytest.approx(base) and max(lrs) == pytest.approx(base)
    assert all(a >= b for a, b in zip(lrs[warm:], lrs[warm + 1 :]))
    assert lr_at(total, base_lr=base, max_steps=total, warmup_steps=warm, min_lr=mn) == pytest.approx(mn)


def test_constant_schedule_and_unknown_name():
    assert lr_at(50, base_lr=0.1, max_steps=100, warmup_steps=5, schedule="constant") == 0.1
    assert lr_at(2, base_lr=0.1, max_steps=100, warmup_steps=5, schedule="constant") == pytest.approx(0.06)
    with pytest.raises(ConfigError, match="unknown schedule 'linear'; choices: cosine, constant"):
        lr_at(0, base_lr=1.0, max_steps=10, schedule="linear")


def test_dino_weight_decay_cosine():
    # DINO utils.cosine_scheduler(0.04, 0.4, ...): final + 0.5 (base - final)(1 + cos(pi i / n))
    n = 50
    for i in range(n + 1):
        expected = 0.4 + 0.5 * (0.04 - 0.4) * (1 + math.cos(math.pi * i / n))
        assert cosine_value(i, start=0.04, end=0.4, max_steps=n) == pytest.approx(expected)
    assert cosine_value(7, start=0.05, end=None, max_steps=n) == 0.05


def _lars_reference(w, grad, mu, lr, wd, m, eta):
    """MoCo v3 moco/optimizer.py LARS.step, transcribed for one parameter."""
    dp = grad.clone()
    if w.ndim > 1:
        dp = dp + wd * w
        pn, un = w.norm(), dp.norm()
        q = eta * pn / un if (pn > 0 and un > 0) else torch.tensor(1.0)
        dp = dp * q
    mu = m * mu + dp
    return w - lr * mu, mu


def test_lars_matches_moco_v3_and_skips_biases():
    torch.manual_seed(0)
    layer = nn.Linear(5, 3)
    opt = LARS([{"params": [layer.weight, layer.bias], "weight_decay": 0.1}], lr=0.5, momentum=0.9)
    ref = {n: (p.detach().clone(), torch.zeros_like(p)) for n, p in layer.named_parameters()}
    for _ in range(3):
        grads = {n: torch.randn_like(p) for n, p in layer.named_parameters()}
        for n, p in layer.named_parameters():
            p.grad = grads[n].clone()
            w, mu = ref[n]
            ref[n] = _lars_reference(w, grads[n], mu, lr=0.5, wd=0.1, m=0.9, eta=0.001)
        opt.step()
    for n, p in layer.named_parameters():
        assert torch.allclose(p, ref[n][0], atol=1e-6), n


def test_lars_exclude_group_flag_disables_adaptation():
    w = nn.Parameter(torch.ones(2, 2))
    w.grad = torch.full((2, 2), 0.5)
    LARS([{"params": [w], "weight_decay": 0.1, "lars_exclude": True}], lr=1.0, momentum=0.0).step()
    assert torch.allclose(w, torch.full((2, 2), 0.5))  # no wd, no trust ratio: w - lr * g


def test_build_optimizer_choices():
    params = [{"params": [nn.Parameter(torch.zeros(2))], "weight_decay": 0.0}]
    assert isinstance(build_optimizer("adamw", params, lr=1e-3, betas=(0.9, 0.95)), torch.optim.AdamW)
    assert isinstance(build_optimizer("lars", params, lr=1e-3), LARS)
    with pytest.raises(ConfigError, match="unknown optimizer 'lamb'; choices: adamw, adam, lars, sgd"):
        build_optimizer("lamb", params, lr=1e-3)
    with pytest.raises(ConfigError, match="no trainable parameters"):
        build_optimizer("adamw", [{"params": []}], lr=1e-3)


class _LoopLARS(torch.optim.Optimizer):
    """The previous per-parameter LARS.step, transcribed (the reference of the foreach version)."""

    def __init__(self, params, lr=0.0, weight_decay=0.0, momentum=0.9, trust_coefficient=0.001):
        defaults = {"lr": lr, "weight_decay": weight_decay, "momentum": momentum}
        super().__init__(params, {**defaults, "trust_coefficient": trust_coefficient})

    @torch.no_grad()
    def step(self):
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


def test_foreach_lars_equals_the_per_parameter_loop():
    def model():
        torch.manual_seed(0)
        net = nn.Sequential(nn.Conv2d(3, 8, 3), nn.BatchNorm2d(8), nn.Flatten(), nn.Linear(8 * 36, 4))
        with torch.no_grad():
            net[0].weight[0].zero_()  # a filter of zeros: not a whole tensor, so the trust ratio applies
        return net

    def groups(net):
        decay = [p for p in net.parameters() if p.ndim > 1]
        rest = [p for p in net.parameters() if p.ndim <= 1]
        zero = nn.Parameter(torch.zeros(3, 3))  # ||w|| = 0: trust ratio 1
        no_grad = nn.Parameter(torch.ones(2, 2))  # skipped
        return [
            {"params": decay + [zero, no_grad], "weight_decay": 0.1},
            {"params": rest, "weight_decay": 0.0, "lars_exclude": True},
        ], zero

    nets = [model(), model()]
    (g_new, zero_new), (g_old, zero_old) = groups(nets[0]), groups(nets[1])
    opts = [LARS(g_new, lr=0.3, momentum=0.9), _LoopLARS(g_old, lr=0.3, momentum=0.9)]
    x = torch.randn(5, 3, 8, 8, generator=torch.Generator().manual_seed(1))
    for _ in range(5):
        for net, opt, zero in zip(nets, opts, (zero_new, zero_old)):
            opt.zero_grad()
            net(x).square().mean().backward()
            zero.grad = torch.ones(3, 3)
            opt.step()
    for a, b in zip(nets[0].parameters(), nets[1].parameters()):
        torch.testing.assert_close(a, b, atol=1e-6, rtol=0)
    torch.testing.assert_close(zero_new, zero_old, atol=1e-6, rtol=0)
    assert not torch.equal(zero_new, torch.zeros(3, 3))
