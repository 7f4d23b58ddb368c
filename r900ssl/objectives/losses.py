"""Pure loss functions and schedules of the three self-supervised objectives R900 compares (Sec. III-B).

Every function here is stateless and runs without ``torch.distributed``; the two that must see all ranks
(:func:`infonce_loss` gathers keys, :func:`update_center` averages the batch centre) go through
:mod:`r900ssl.engine.dist`, whose helpers are the identity on one process. Softmaxes and squared errors
are computed in float32 with autocast disabled, so bf16/fp16 training keeps a numerically safe loss.

>>> import torch
>>> q, k = torch.randn(4, 8), torch.randn(4, 8)
>>> float(infonce_loss(q, k, temperature=0.2)) > 0
True
>>> imgs = torch.randn(2, 3, 32, 32)
>>> torch.equal(unpatchify(patchify(imgs, 8), 8), imgs)
True
"""

from __future__ import annotations

import contextlib
import math

import torch
import torch.nn.functional as F

from r900ssl.engine import dist
from r900ssl.errors import ConfigError, DataError


def _full_precision(x: torch.Tensor):
    """Disable autocast for the enclosed ops (a softmax over 65k logits in bf16 loses the tail)."""
    if x.device.type in ("cuda", "cpu", "xpu", "mps"):
        return torch.autocast(device_type=x.device.type, enabled=False)
    return contextlib.nullcontext()


# ---------------------------------------------------------------------------------------------------
# MAE (He et al., "Masked Autoencoders Are Scalable Vision Learners", CVPR 2022)
# ---------------------------------------------------------------------------------------------------


def patchify(images: torch.Tensor, patch_size: int) -> torch.Tensor:
    """``(B, C, H, W)`` images to ``(B, L, p*p*C)`` patches in row-major patch order, pixels (p, p, C).

    The layout matches MAE's ``patchify`` (``nchpwq -> nhwpqc``), so a target patch lines up with the
    ViT token of the same index.
    """
    if images.ndim != 4:
        raise DataError(f"patchify expects (B, C, H, W) images, got shape {tuple(images.shape)}")
    b, c, h, w = images.shape
    p = int(patch_size)
    if p <= 0 or h % p or w % p:
        raise DataError(f"image size {h}x{w} is not divisible by patch size {p}")
    x = images.reshape(b, c, h // p, p, w // p, p)
    x = torch.einsum("nchpwq->nhwpqc", x)
    return x.reshape(b, (h // p) * (w // p), p * p * c)


def unpatchify(patches: torch.Tensor, patch_size: int, grid: tuple[int, int] | None = None) -> torch.Tensor:
    """Inverse of :func:`patchify`: ``(B, L, p*p*C)`` to ``(B, C, H, W)``; ``grid`` defaults to square."""
    b, length, dim = patches.shape
    p = int(patch_size)
    if grid is None:
        side = math.isqrt(length)
        if side * side != length:
            raise DataError(f"{length} patches do not form a square grid; pass grid=(rows, cols)")
        grid = (side, side)
    gh, gw = grid
    if gh * gw != length or dim % (p * p):
        raise DataError(f"patches of shape {tuple(patches.shape)} do not fit grid {grid} with patch size {p}")
    c = dim // (p * p)
    x = patches.reshape(b, gh, gw, p, p, c)
    x = torch.einsum("nhwpqc->nchpwq", x)
    return x.reshape(b, c, gh * p, gw * p)


def random_masking(
    tokens: torch.Tensor, mask_ratio: float, generator: torch.Generator | None = None
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """MAE's per-sample random masking by argsort of uniform noise (MAE Sec. 3, "Masking").

    Args:
        tokens: ``(B, L, D)`` patch tokens (position embedding already added).
        mask_ratio: fraction of patches removed (MAE: 0.75, so 25 % are kept).
        generator: optional RNG, for reproducible tests.

    Returns:
        ``kept`` ``(B, L_keep, D)`` with ``L_keep = int(L * (1 - mask_ratio))``, ``mask`` ``(B, L)``
        float with 1 = masked (removed) and 0 = kept, in the original patch order, and
        ``ids_restore`` ``(B, L)`` that un-shuffles ``cat(kept, mask_tokens)`` back to patch order.
    """
    if not 0.0 <= float(mask_ratio) < 1.0:
        raise ConfigError(f"mask_ratio must be in [0, 1), got {mask_ratio}")
    b, length, d = tokens.shape
    keep = int(length * (1.0 - float(mask_ratio)))
    if keep < 1:
        raise ConfigError(f"mask_ratio {mask_ratio} keeps no patch out of {length}")
    noise = torch.rand(b, length, device=tokens.device, generator=generator)
    ids_shuffle = torch.argsort(noise, dim=1)
    ids_restore = torch.argsort(ids_shuffle, dim=1)
    ids_keep = ids_shuffle[:, :keep]
    kept = torch.gather(tokens, 1, ids_keep.unsqueeze(-1).expand(-1, -1, d))
    mask = torch.ones(b, length, device=tokens.device, dtype=tokens.dtype)
    mask[:, :keep] = 0
    mask = torch.gather(mask, 1, ids_restore)
    return kept, mask, ids_restore


def mae_loss(
    pred: torch.Tensor, target_patches: torch.Tensor, mask: torch.Tensor, norm_pix: bool = True
) -> torch.Tensor:
    """MAE reconstruction loss: mean squared error over the masked patches only.

    R900 Eq. (2): ``L = 1/|M| sum_{i in M} || dec(f(I_masked))_i - I_i ||^2``. As in MAE's code, the
    squared error of a patch is averaged over its ``p*p*C`` pixel values (R900's squared norm divided by
    the constant ``p*p*C``), and with ``norm_pix`` (MAE's recommended setting) each target patch is first
    normalised by its own mean and variance.

    Args:
        pred: ``(B, L, p*p*C)`` decoder output for every patch.
        target_patches: ``(B, L, p*p*C)`` :func:`patchify` of the input image.
        mask: ``(B, L)``, 1 for masked patches (the loss ignores the others), 0 for visible ones.
        norm_pix: normalise each target patch (MAE Sec. 4 "Reconstruction target", default on).
    """
    if pred.shape != target_patches.shape or mask.shape != pred.shape[:2]:
        raise DataError(
            f"mae_loss: pred {tuple(pred.shape)}, target {tuple(target_patches.shape)} and mask "
            f"{tuple(mask.shape)} must be (B, L, P), (B, L, P) and (B, L)"
        )
    with _full_precision(pred):
        pred = pred.float()
        target = target_patches.float()
        if norm_pix:
            mean = target.mean(dim=-1, keepdim=True)
            var = target.var(dim=-1, keepdim=True)
            target = (target - mean) / (var + 1.0e-6).sqrt()
        per_patch = (pred - target).pow(2).mean(dim=-1)
        mask = mask.float()
        return (per_patch * mask).sum() / mask.sum().clamp_min(1.0)


# ---------------------------------------------------------------------------------------------------
# MoCo v3 (Chen, Xie & He, "An Empirical Study of Training Self-Supervised Vision Transformers", ICCV 2021)
# ---------------------------------------------------------------------------------------------------


def infonce_loss(q: torch.Tensor, k: torch.Tensor, temperature: float) -> torch.Tensor:
    """MoCo v3's InfoNCE with the ``2 * tau`` scaling (MoCo v3 Alg. 1, ``ctr``); R900 Eq. (3).

    ``q`` and ``k`` are L2-normalised; the keys of every rank are gathered so each query sees the whole
    global batch as negatives, and query ``i`` of rank ``r`` has its positive at ``i + r * B``. The
    cross-entropy is multiplied by ``2 * tau`` as in MoCo v3 (it makes the gradient scale independent
    of ``tau``). Keys that require grad are gathered with gradient (``gather_with_grad``), others (the
    momentum encoder's) without.

    Args:
        q: ``(B, D)`` queries of this rank.
        k: ``(B, D)`` keys of this rank, same order as ``q`` (row ``i`` is ``q_i``'s positive).
        temperature: ``tau`` > 0 (MoCo v3: 0.2 for ViT, 1.0 for ResNet).
    """
    if q.ndim != 2 or q.shape != k.shape:
        raise DataError(f"infonce_loss: q {tuple(q.shape)} and k {tuple(k.shape)} must both be (B, D)")
    if not temperature > 0:
        raise ConfigError(f"temperature must be > 0, got {temperature}")
    with _full_precision(q):
        q = F.normalize(q.float(), dim=1)
        k = F.normalize(k.float(), dim=1)
        k_all = dist.gather_with_grad(k) if k.requires_grad else dist.gather_no_grad(k)
        logits = q @ k_all.t() / temperature
        labels = torch.arange(q.shape[0], device=q.device) + q.shape[0] * dist.rank()
        return F.cross_entropy(logits, labels) * (2.0 * temperature)


# ---------------------------------------------------------------------------------------------------
# DINO (Caron et al., "Emerging Properties in Self-Supervised Vision Transformers", ICCV 2021)
# ---------------------------------------------------------------------------------------------------


def dino_loss(
    student_out: torch.Tensor,
    teacher_out: torch.Tensor,
    center: torch.Tensor,
    student_temp: float,
    teacher_temp: float,
) -> torch.Tensor:
    """DINO's cross-entropy ``-P_t . log P_s`` over all (teacher global view, other student view) pairs.

    R900 Eq. (4) and DINO Alg. 1: the teacher's logits are centred and sharpened,
    ``P_t = softmax((t - c) / tau_t)`` (no gradient), the student's ``P_s = softmax(s / tau_s)``; the
    loss averages ``sum_k -P_t log P_s`` over the batch and over every pair of teacher view ``a`` and
    student view ``b != a`` (student views ``0 .. V_t-1`` are the same global crops the teacher saw).

    Args:
        student_out: ``(V_s, B, K)`` student head outputs, the ``V_t`` global crops first.
        teacher_out: ``(V_t, B, K)`` teacher head outputs of the global crops.
        center: ``(K,)`` or ``(1, K)`` running centre of the teacher outputs.
        student_temp: ``tau_s`` (DINO: 0.1).
        teacher_temp: ``tau_t`` (DINO: 0.04 after warm-up).
    """
    if student_out.ndim != 3 or teacher_out.ndim != 3 or student_out.shape[1:] != teacher_out.shape[1:]:
        raise DataError(
            f"dino_loss: student {tuple(student_out.shape)} and teacher {tuple(teacher_out.shape)} "
            "must be (V_s, B, K) and (V_t, B, K)"
        )
    n_student, n_teacher = student_out.shape[0], teacher_out.shape[0]
    if n_teacher > n_student or n_student < 2:
        raise DataError(
            f"dino_loss needs >= 2 student views and <= as many teacher views, got {n_student}/{n_teacher}"
        )
    with _full_precision(student_out):
        log_ps = F.log_softmax(student_out.float() / student_temp, dim=-1)
        pt = F.softmax(
            (teacher_out.float().detach() - center.float().reshape(1, 1, -1)) / teacher_temp, dim=-1
        )
        batch = student_out.shape[1]
        # cross[a, b] = mean over the batch of -P_t(view a) . log P_s(view b), as one matmul.
        cross = -(pt.reshape(n_teacher, -1) @ log_ps.reshape(n_student, -1).t()) / batch
        same_view = torch.eye(n_teacher, n_student, dtype=torch.bool, device=cross.device)
        return cross.masked_select(~same_view).mean()


@torch.no_grad()
def update_center(center: torch.Tensor, teacher_out: torch.Tensor, momentum: float) -> torch.Tensor:
    """DINO's centre EMA ``c <- m c + (1 - m) mean(teacher_out)``, the mean taken over all ranks.

    ``teacher_out`` is ``(..., K)`` (every teacher view of the local batch); equal local batch sizes on
    every rank make the all-reduced mean the global-batch mean, as DINO's ``update_center``. Returns the
    new centre (same shape and dtype as ``center``); ``center`` is not modified.
    """
    batch_mean = teacher_out.detach().float().reshape(-1, teacher_out.shape[-1]).mean(dim=0)
    batch_mean = dist.all_reduce_mean(batch_mean)
    new = center.float().reshape(-1) * momentum + batch_mean * (1.0 - momentum)
    return new.reshape(center.shape).to(center.dtype)


# ---------------------------------------------------------------------------------------------------
# Schedules and the momentum (EMA) update shared by MoCo v3 and DINO
# ---------------------------------------------------------------------------------------------------


def cosine_momentum(step: int, max_steps: int, base: float) -> float:
    """``m = 1 - (1 - m0) * (cos(pi * t / T) + 1) / 2``: ``m0`` at step 0, 1 at ``max_steps``.

    MoCo v3 (``--moco-m-cos``, ``adjust_moco_momentum``) and DINO (``momentum_schedule``) raise the
    momentum of the key encoder / teacher to 1 with this half-cosine, evaluated per iteration.
    """
    if max_steps <= 0:
        raise ConfigError(f"max_steps must be > 0, got {max_steps}")
    t = min(max(step, 0), max_steps) / max_steps
    return 1.0 - (1.0 - base) * (math.cos(math.pi * t) + 1.0) / 2.0


def teacher_temperature(step: int, warmup_steps: int, start: float, end: float) -> float:
    """DINO's teacher-temperature warm-up at 0-based ``step``: ``np.linspace(start, end, warmup_steps)``
    for the first ``warmup_steps`` steps (so the last warm-up step already uses ``end``), then ``end``.

    DINO defaults: 0.04 -> 0.04 (no warm-up needed); its README recommends 0.04 -> 0.07 over 30 epochs
    when a larger temperature is wanted.

    >>> [round(teacher_temperature(i, 4, 0.04, 0.07), 3) for i in range(5)]
    [0.04, 0.05, 0.06, 0.07, 0.07]
    """
    if warmup_steps <= 0 or step >= warmup_steps:
        return float(end)
    if warmup_steps == 1:  # np.linspace(start, end, 1) == [start]
        return float(start)
    return float(start) + (float(end) - float(start)) * max(step, 0) / (warmup_steps - 1)
