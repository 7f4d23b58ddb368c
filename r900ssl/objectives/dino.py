"""DINO: self-distillation with no labels (Caron et al., "Emerging Properties in Self-Supervised Vision
Transformers", ICCV 2021).

R900 Sec. III-B, Eq. (4): a student (encoder + DINO head) sees 2 global and ``n`` local crops of a frame,
a teacher (an EMA of the student) only the 2 global crops; the student matches the teacher's centred and
sharpened distribution, ``-P_t . log P_s``, over all pairs of different views. Defaults are DINO's
(``main_dino.py`` for ViT-S/16): head 3 layers, 2048 hidden, 256 bottleneck, 65536 outputs, weight-normed
last layer with fixed norm; student temperature 0.1; teacher temperature 0.04 (linear warm-up from 0.04,
so none by default); centre momentum 0.9; teacher momentum 0.996 raised to 1 by a cosine schedule; last
layer frozen for the first epoch; 2 global crops (224 px, scale 0.4-1) and 8 local crops (96 px,
scale 0.05-0.4). DINO's optimiser settings (AdamW, lr 5e-4 x batch/256, weight decay cosine 0.04 ->
0.4, gradient clip 3.0, 10 warm-up epochs) are the trainer's configuration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from r900ssl.engine.ema import ema_update
from r900ssl.errors import ConfigError, DataError
from r900ssl.objectives import OBJECTIVES
from r900ssl.objectives.base import (
    Objective,
    ObjectiveConfig,
    frozen_copy,
    paired_parameters,
    register_objective_schema,
    unwrap,
)
from r900ssl.objectives.heads import DINOHead
from r900ssl.objectives.losses import (
    cosine_momentum,
    dino_loss,
    teacher_temperature,
    update_center,
)

#: Teacher entropy at or above this share of log K counts as the uniform collapse.
UNIFORM_SHARE = 0.98


def uniform_collapse(teacher_entropy: float, out_dim: int) -> str | None:
    """The uniform collapse, read from the mean entropy of the teacher's targets.

    Centring without enough sharpening drives every teacher target to the uniform distribution over the
    K outputs: entropy log K, loss log K, and nothing left for the student to match (DINO Sec. 5.3).
    Per-sample entropy cannot show the other collapse (one dimension for every image), since healthy
    sharpened targets are peaked too, so that one is not judged here.
    """
    top = math.log(out_dim)
    if out_dim > 1 and teacher_entropy >= UNIFORM_SHARE * top:
        return (
            f"DINO collapsed to the uniform output: teacher entropy {teacher_entropy:.3f} of "
            f"log {out_dim} = {top:.3f} at the end of training"
        )
    return None


def multicrop_forward(encoder: nn.Module, head: nn.Module, crops: list[torch.Tensor]) -> torch.Tensor:
    """DINO's ``MultiCropWrapper``: one backbone pass per run of same-resolution crops, one head pass.

    Returns ``(n_crops, B, K)`` in the order of ``crops``.
    """
    feats, start = [], 0
    while start < len(crops):
        end = start + 1
        while end < len(crops) and crops[end].shape[-2:] == crops[start].shape[-2:]:
            end += 1
        feats.append(encoder(torch.cat(crops[start:end])))
        start = end
    out = head(torch.cat(feats))
    return out.reshape(len(crops), crops[0].shape[0], -1)


def allow_any_image_size(backbone: nn.Module) -> None:
    """Let a timm ViT take crops of any multiple of its patch size (local crops are 96 px, global 224).

    What timm's ``dynamic_img_size=True`` sets at construction: NHWC patch tokens and a position
    embedding resampled (bicubic) to the token grid, which is DINO's ``interpolate_pos_encoding``.
    """
    from timm.layers import Format

    if getattr(backbone, "dynamic_img_size", True):
        return
    backbone.dynamic_img_size = True
    backbone.patch_embed.strict_img_size = False
    backbone.patch_embed.flatten = False
    backbone.patch_embed.output_fmt = Format.NHWC


def without_stochastic_depth(module: nn.Module) -> nn.Module:
    """Turn off drop-path in ``module`` (DINO's teacher is built without it; the student keeps 0.1)."""
    from timm.layers import DropPath

    for m in module.modules():
        if isinstance(m, DropPath):
            m.drop_prob = 0.0
    return module


@dataclass
class DINOConfig(ObjectiveConfig):
    """DINO's options (``r900ssl/configs/objective/dino.yaml``: main_dino.py's ViT-S/16 defaults). Weight
    decay 0.04 -> 0.4 and gradient clipping 3.0 are trainer settings."""

    owner = "dino"

    out_dim: int = 65536
    """DINO head output dimension K (--out_dim)"""
    hidden_dim: int = 2048
    """DINO head MLP hidden width"""
    bottleneck_dim: int = 256
    """DINO head bottleneck before the weight-normed last layer"""
    head_layers: int = 3
    """DINO head MLP depth"""
    use_bn_in_head: bool = False
    """BatchNorm in the head MLP (--use_bn_in_head)"""
    norm_last_layer: bool = True
    """fix the weight-norm magnitude of the last layer at 1 (--norm_last_layer)"""
    student_temp: float = 0.1
    """student softmax temperature tau_s"""
    teacher_temp: float = 0.04
    """teacher softmax temperature tau_t after the warm-up (--teacher_temp)"""
    warmup_teacher_temp: float = 0.04
    """teacher temperature at step 0 (--warmup_teacher_temp)"""
    warmup_teacher_temp_steps: int = 0
    """linear warm-up length of the teacher temperature, in steps"""
    center_momentum: float = 0.9
    """EMA momentum of the teacher-output centre"""
    momentum_teacher: float = 0.996
    """base teacher EMA momentum, raised to 1 by a per-step cosine (--momentum_teacher)"""
    freeze_last_layer_steps: int = 1251
    """steps without last-layer updates (--freeze_last_layer: one epoch of 1.28M frames at batch 1024)"""

    def __post_init__(self) -> None:
        for key in ("student_temp", "teacher_temp", "warmup_teacher_temp"):
            if not getattr(self, key) > 0:
                raise ConfigError(f"{key} must be > 0, got {getattr(self, key)}")
        for key in ("center_momentum", "momentum_teacher"):
            if not 0.0 <= getattr(self, key) <= 1.0:
                raise ConfigError(f"{key} must be in [0, 1], got {getattr(self, key)}")
        if self.out_dim < 1:
            raise ConfigError(f"out_dim must be >= 1, got {self.out_dim}")


@OBJECTIVES.register("dino")
class DINO(Objective):
    """DINO on a ViT or ResNet encoder. The teacher's encoder is what DINO releases and R900 exports.

    ViT encoders are switched to timm's ``dynamic_img_size`` so that local crops (96 px) and global
    crops (224 px) go through the same weights, the position embedding resampled as in DINO.
    """

    name = "dino"
    views = "dino"
    config_class = DINOConfig
    num_views = None
    min_views = 2
    num_global_views = 2

    def __init__(self, encoder: nn.Module, **options):
        cfg = DINOConfig.from_dict(options)
        super().__init__(encoder, cfg)
        self.student_temp = float(cfg.student_temp)
        self.teacher_temp = float(cfg.teacher_temp)
        self.warmup_teacher_temp = float(cfg.warmup_teacher_temp)
        self.warmup_teacher_temp_steps = int(cfg.warmup_teacher_temp_steps)
        self.center_momentum = float(cfg.center_momentum)
        self.base_momentum_teacher = float(cfg.momentum_teacher)
        self.freeze_last_layer_steps = int(cfg.freeze_last_layer_steps)
        if self.is_vit:
            allow_any_image_size(encoder.backbone)
        self.head = DINOHead(
            encoder.feature_dim,
            cfg.out_dim,
            hidden_dim=cfg.hidden_dim,
            bottleneck_dim=cfg.bottleneck_dim,
            num_layers=cfg.head_layers,
            use_bn=cfg.use_bn_in_head,
            norm_last_layer=cfg.norm_last_layer,
        )
        self.teacher_encoder = without_stochastic_depth(frozen_copy(self.encoder))
        self.teacher_head = frozen_copy(self.head)
        self.register_buffer("center", torch.zeros(1, cfg.out_dim))
        # the teacher momentum of the cosine schedule; a buffer so that a resumed run logs the same value
        self.register_buffer("momentum_teacher", torch.tensor(float(cfg.momentum_teacher)))

    def collapse(self, metrics: dict[str, float]) -> str | None:
        entropy = metrics.get("teacher_entropy")
        return None if entropy is None else uniform_collapse(float(entropy), int(self.center.shape[-1]))

    def export_encoder(self) -> nn.Module:
        """DINO evaluates and releases the teacher's backbone (DINO Sec. 5.1 "teacher performs better")."""
        return self.teacher_encoder

    def current_teacher_temp(self, step: int) -> float:
        return teacher_temperature(
            step, self.warmup_teacher_temp_steps, self.warmup_teacher_temp, self.teacher_temp
        )

    def training_step(self, batch: dict, step: int) -> dict[str, torch.Tensor]:
        crops = self.check_views(batch)
        n_global = self.num_global_views
        if any(c.shape != crops[0].shape for c in crops[:n_global]):
            raise DataError(
                f"DINO's first {n_global} views are the global crops and must have the same shape, got "
                f"{[tuple(c.shape) for c in crops[:n_global]]}"
            )
        patch = getattr(self.encoder, "patch_size", None) if self.is_vit else None
        if patch and any(c.shape[-1] % patch or c.shape[-2] % patch for c in crops):
            raise DataError(
                f"DINO crops of sizes {sorted({tuple(c.shape[-2:]) for c in crops})} must be multiples of "
                f"the ViT patch size {patch}"
            )
        if any(c.shape[0] != crops[0].shape[0] for c in crops):
            raise DataError(f"all DINO views need the same batch size, got {[c.shape[0] for c in crops]}")
        with torch.no_grad():
            teacher_out = multicrop_forward(self.teacher_encoder, self.teacher_head, crops[:n_global])
        student_out = multicrop_forward(self.encoder, self.head, crops)
        temp = self.current_teacher_temp(step)
        loss = dino_loss(student_out, teacher_out, self.center, self.student_temp, temp)
        with torch.no_grad():
            pt = torch.softmax((teacher_out.float() - self.center) / temp, dim=-1)
            # entropy of the teacher's targets: collapse to one dimension drives it to 0, to uniform to log K
            entropy = -(pt * torch.log(pt.clamp_min(1e-12))).sum(-1).mean()
            self.center.copy_(update_center(self.center, teacher_out, self.center_momentum))
        return {
            "loss": loss,
            "teacher_temp": torch.tensor(temp),
            "teacher_entropy": entropy,
            "momentum_teacher": self.momentum_teacher.clone(),
        }

    def on_after_backward(self, step: int) -> None:
        # DINO's cancel_gradients_last_layer: no update (not even weight decay) while frozen.
        if step < self.freeze_last_layer_steps:
            for p in unwrap(self.head).last_layer.parameters():
                p.grad = None

    @torch.no_grad()
    def on_step_end(self, step: int, max_steps: int) -> None:
        m = cosine_momentum(step, max_steps, self.base_momentum_teacher)
        self.momentum_teacher.fill_(m)
        target, source = paired_parameters(
            [self.encoder, self.head], [self.teacher_encoder, self.teacher_head]
        )
        ema_update(target, source, m)


register_objective_schema(DINOConfig)
