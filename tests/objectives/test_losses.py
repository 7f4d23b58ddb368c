"""Each loss against a direct, loop-by-loop transcription of its paper's equation (float64, no vectorisation)."""

import math

import numpy as np
import pytest
import torch

from r900ssl.errors import ConfigError, DataError
from r900ssl.objectives.losses import (
    cosine_momentum,
    dino_loss,
    infonce_loss,
    mae_loss,
    patchify,
    random_masking,
    teacher_temperature,
    unpatchify,
    update_center,
)


def _gen(seed=0):
    return torch.Generator().manual_seed(seed)


# ------------------------------------------------------------------------------------------------ MAE


def _patch(img, i, p):
    """Patch ``i`` (row-major) of one (C, H, W) image as a flat list in (row, col, channel) order."""
    gw = img.shape[2] // p
    r, c = divmod(i, gw)
    block = img[:, r * p : (r + 1) * p, c * p : (c + 1) * p]
    return [float(block[ch, y, x]) for y in range(p) for x in range(p) for ch in range(img.shape[0])]


def _mae_paper(pred, imgs, mask, p, norm_pix):
    """R900 Eq. (2): 1/|M| sum_{i in M} ||pred_i - I_i||^2, with MAE's per-pixel mean (divide by p*p*C)."""
    total, n_masked = 0.0, 0
    for b in range(imgs.shape[0]):
        for i in range(mask.shape[1]):
            if mask[b, i] != 1:
                continue
            target = _patch(imgs[b], i, p)
            if norm_pix:
                mu = sum(target) / len(target)
                var = sum((t - mu) ** 2 for t in target) / (len(target) - 1)  # unbiased, as torch.var
                target = [(t - mu) / math.sqrt(var + 1e-6) for t in target]
            sq = sum((float(pred[b, i, j]) - target[j]) ** 2 for j in range(len(target)))
            total += sq / len(target)
            n_masked += 1
    return total / n_masked


@pytest.mark.parametrize("norm_pix", [True, False])
def test_mae_loss_matches_paper_equation(norm_pix):
    p, imgs = 4, torch.randn(2, 3, 8, 12, generator=_gen(1))
    pred = torch.randn(2, 6, p * p * 3, generator=_gen(2))
    mask = torch.tensor([[1, 0, 1, 1, 0, 1], [0, 0, 1, 0, 1, 1]], dtype=torch.float32)
    got = mae_loss(pred, patchify(imgs, p), mask, norm_pix=norm_pix)
    assert float(got) == pytest.approx(_mae_paper(pred, imgs, mask, p, norm_pix), rel=1e-5)


def test_mae_loss_ignores_visible_patches():
    target = torch.randn(2, 6, 48, generator=_gen(3))
    pred = torch.randn(2, 6, 48, generator=_gen(4), requires_grad=True)
    mask = torch.tensor([[1, 0, 1, 1, 0, 1], [0, 0, 1, 0, 1, 1]], dtype=torch.float32)
    loss = mae_loss(pred, target, mask)
    loss.backward()
    visible = mask == 0
    assert torch.all(pred.grad[visible] == 0)
    assert torch.all(pred.grad[~visible].abs().sum(-1) > 0)
    moved = pred.detach().clone()
    moved[visible] += 100.0
    assert torch.equal(mae_loss(moved, target, mask), loss.detach())


def test_patchify_layout_and_roundtrip():
    imgs = torch.randn(2, 3, 8, 12, generator=_gen(5))
    patches = patchify(imgs, 4)
    assert patches.shape == (2, 6, 48)
    assert patches[1, 4].tolist() == pytest.approx(_patch(imgs[1], 4, 4))
    assert torch.equal(unpatchify(patches, 4, grid=(2, 3)), imgs)
    with pytest.raises(DataError, match="not divisible by patch size 5"):
        patchify(imgs, 5)


def test_random_masking_keeps_a_quarter_per_sample():
    tokens = torch.arange(2 * 16 * 3, dtype=torch.float32).reshape(2, 16, 3)
    kept, mask, ids_restore = random_masking(tokens, 0.75, generator=_gen(6))
    assert kept.shape == (2, 4, 3) and mask.shape == (2, 16)
    assert mask.sum(1).tolist() == [12.0, 12.0]
    for b in range(2):
        # the kept tokens are exactly the rows with mask 0, and ids_restore un-shuffles them
        assert sorted(kept[b, :, 0].tolist()) == sorted(tokens[b, mask[b] == 0, 0].tolist())
        filler = torch.full((12, 3), -1.0)
        restored = torch.cat([kept[b], filler])[ids_restore[b]]
        assert torch.equal(restored[mask[b] == 0], tokens[b, mask[b] == 0])
    assert not torch.equal(mask[0], mask[1])  # per-sample shuffle
    with pytest.raises(ConfigError, match="mask_ratio must be in"):
        random_masking(tokens, 1.0)


# ------------------------------------------------------------------------------------------------ InfoNCE


def _infonce_paper(q, k, tau):
    """R900 Eq. (3) per query, -log exp(q.k+/tau) / (exp(q.k+/tau) + sum_k- exp(q.k-/tau)), times 2 tau."""
    q = [[float(v) for v in row] for row in q]
    k = [[float(v) for v in row] for row in k]

    def unit(v):
        n = math.sqrt(sum(x * x for x in v))
        return [x / n for x in v]

    q, k = [unit(v) for v in q], [unit(v) for v in k]

    def dot(a, b):
        return sum(x * y for x, y in zip(a, b))

    losses = []
    for i, qi in enumerate(q):
        pos = math.exp(dot(qi, k[i]) / tau)
        neg = sum(math.exp(dot(qi, kj) / tau) for j, kj in enumerate(k) if j != i)
        losses.append(-math.log(pos / (pos + neg)))
    return sum(losses) / len(losses) * 2 * tau


@pytest.mark.parametrize("tau", [0.2, 1.0])
def test_infonce_matches_paper_equation(tau):
    q, k = torch.randn(6, 5, generator=_gen(7)), torch.randn(6, 5, generator=_gen(8))
    assert float(infonce_loss(q, k, tau)) == pytest.approx(_infonce_paper(q, k, tau), rel=1e-5)


def test_infonce_is_low_for_matching_pairs_and_rejects_bad_input():
    k = torch.randn(8, 16, generator=_gen(9))
    assert float(infonce_loss(k * 3.0, k, 0.2)) < float(infonce_loss(k.roll(1, 0), k, 0.2))
    with pytest.raises(DataError, match=r"q \(8, 16\) and k \(4, 16\)"):
        infonce_loss(k, k[:4], 0.2)
    with pytest.raises(ConfigError, match="temperature must be > 0, got 0"):
        infonce_loss(k, k, 0)


# ------------------------------------------------------------------------------------------------ DINO


def _softmax(v):
    m = max(v)
    e = [math.exp(x - m) for x in v]
    s = sum(e)
    return [x / s for x in e]


def _dino_paper(student, teacher, center, ts, tt):
    """R900 Eq. (4), -P_t . log P_s, averaged over the batch and over (teacher view a, student view b != a)."""
    terms = []
    for a in range(teacher.shape[0]):
        for b in range(student.shape[0]):
            if a == b:
                continue
            per_sample = []
            for n in range(student.shape[1]):
                pt = _softmax(
                    [(float(teacher[a, n, j]) - float(center[j])) / tt for j in range(teacher.shape[2])]
                )
                ps = _softmax([float(student[b, n, j]) / ts for j in range(student.shape[2])])
                per_sample.append(-sum(pt[j] * math.log(ps[j]) for j in range(len(pt))))
            terms.append(sum(per_sample) / len(per_sample))
    return sum(terms) / len(terms)


def test_dino_loss_matches_paper_equation():
    student = torch.randn(5, 3, 8, generator=_gen(10))  # 2 global + 3 local crops
    teacher = torch.randn(2, 3, 8, generator=_gen(11))
    center = torch.randn(8, generator=_gen(12)) * 0.1
    got = dino_loss(student, teacher, center, student_temp=0.1, teacher_temp=0.04)
    assert float(got) == pytest.approx(_dino_paper(student, teacher, center, 0.1, 0.04), rel=1e-5)


def test_dino_loss_sends_no_gradient_to_the_teacher():
    student = torch.randn(4, 2, 8, generator=_gen(13), requires_grad=True)
    teacher = torch.randn(2, 2, 8, generator=_gen(14), requires_grad=True)
    dino_loss(student, teacher, torch.zeros(8), 0.1, 0.04).backward()
    assert teacher.grad is None and student.grad.abs().sum() > 0
    with pytest.raises(DataError, match="must be"):
        dino_loss(student[:, :, :4], teacher, torch.zeros(8), 0.1, 0.04)


def test_update_center_is_the_ema_of_the_batch_mean():
    center = torch.randn(1, 6, generator=_gen(15))
    teacher = torch.randn(2, 5, 6, generator=_gen(16))
    got = update_center(center, teacher, 0.9)
    rows = [[float(v) for v in r] for r in teacher.reshape(-1, 6)]
    expected = [0.9 * float(center[0, j]) + 0.1 * sum(r[j] for r in rows) / len(rows) for j in range(6)]
    assert got.shape == center.shape
    assert got[0].tolist() == pytest.approx(expected, rel=1e-5)


def test_losses_are_float32_under_bf16_autocast():
    student = torch.randn(4, 2, 1000, generator=_gen(17)).bfloat16()
    teacher = torch.randn(2, 2, 1000, generator=_gen(18)).bfloat16()
    q, k = torch.randn(8, 16).bfloat16(), torch.randn(8, 16).bfloat16()
    with torch.autocast("cpu", dtype=torch.bfloat16):
        d = dino_loss(student, teacher, torch.zeros(1000), 0.1, 0.04)
        c = infonce_loss(q, k, 0.2)
    assert d.dtype == torch.float32 and c.dtype == torch.float32
    ref = dino_loss(student.float(), teacher.float(), torch.zeros(1000), 0.1, 0.04)
    assert float(d) == pytest.approx(float(ref), rel=1e-6)
    assert float(c) == pytest.approx(float(infonce_loss(q.float(), k.float(), 0.2)), rel=1e-6)
    # extreme logits stay finite thanks to log-softmax
    huge = torch.full((2, 2, 10), 1e4)
    assert torch.isfinite(dino_loss(torch.cat([huge, -huge]), huge, torch.zeros(10), 0.1, 0.04))


# ------------------------------------------------------------------------------------------------ schedules


def test_cosine_momentum_schedule():
    assert cosine_momentum(0, 100, 0.99) == pytest.approx(0.99)
    assert cosine_momentum(50, 100, 0.99) == pytest.approx(0.995)
    assert cosine_momentum(100, 100, 0.99) == pytest.approx(1.0)
    t = 30
    assert cosine_momentum(t, 100, 0.996) == pytest.approx(1 - 0.004 * (math.cos(math.pi * t / 100) + 1) / 2)
    with pytest.raises(ConfigError, match="max_steps must be > 0, got 0"):
        cosine_momentum(0, 0, 0.99)


def test_teacher_temperature_warmup():
    assert teacher_temperature(0, 11, 0.04, 0.07) == pytest.approx(0.04)
    assert teacher_temperature(5, 11, 0.04, 0.07) == pytest.approx(0.055)
    assert teacher_temperature(10, 11, 0.04, 0.07) == pytest.approx(0.07)
    assert teacher_temperature(500, 11, 0.04, 0.07) == pytest.approx(0.07)
    assert teacher_temperature(0, 0, 0.04, 0.07) == pytest.approx(0.07)


@pytest.mark.parametrize("warmup", [1, 2, 3, 10, 30])
def test_teacher_temperature_equals_dinos_linspace_schedule(warmup):
    # DINO main_dino.py: np.concatenate((np.linspace(warmup_temp, temp, warmup), np.ones(n - warmup) * temp))
    n = warmup + 5
    reference = np.concatenate((np.linspace(0.04, 0.07, warmup), np.ones(n - warmup) * 0.07))
    ours = [teacher_temperature(i, warmup, 0.04, 0.07) for i in range(n)]
    assert ours == pytest.approx(reference.tolist(), abs=1e-12)
