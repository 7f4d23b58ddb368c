"""MoCo v3: contrastive learning with a momentum encoder (Chen, Xie & He, "An Empirical Study of Training
Self-Supervised Vision Transformers", ICCV 2021).

R900 Sec. III-B, Eq. (3), and the objective whose ViT-S encoder R900 found best (Tab. IV). Two augmented
views of a frame go through the base encoder + projector + predictor (queries) and through the momentum
encoder + momentum projector (keys, no gradient); the symmetric InfoNCE
``ctr(q1, k2) + ctr(q2, k1)`` uses the keys of the whole global batch as negatives and the ``2 tau``
scaling. Defaults from MoCo v3 (Sec. 4 and its CONFIG.md):

==================  ======================  ==========================
setting             ViT                     ResNet
==================  ======================  ==========================
projector           3 layers, 4096 -> 256   2 layers, 4096 -> 256
predictor           2 layers, 4096 -> 256   2 layers, no last BN
temperature         0.2                     1.0
momentum m0         0.99, cosine to 1       0.99, cosine to 1
patch embedding     random, frozen          -
==================  ======================  ==========================

MoCo v3's optimisers (ViT: AdamW lr 1.5e-4 x batch/256, wd 0.1, 40 warm-up epochs; ResNet: LARS lr 0.6,
wd 1e-6) belong to the trainer configuration.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from r900ssl.encoders.posembed import fix_sincos_pos_embed
from r900ssl.engine.ema import ema_update
from r900ssl.errors import ConfigError, DataError
from r900ssl.objectives import OBJECTIVES
from r900ssl.objectives.base import (
    Objective,
    ObjectiveConfig,
    frozen_copy,
    paired_parameters,
    register_objective_schema,
)
from r900ssl.objectives.heads import freeze_patch_embedding, moco_mlp
from r900ssl.objectives.losses import cosine_momentum, infonce_loss

_VIT_DEFAULTS = {"temperature": 0.2, "projector_layers": 3, "predictor_last_bn": True}
_RESNET_DEFAULTS = {"temperature": 1.0, "projector_layers": 2, "predictor_last_bn": False}


@dataclass
class MoCoV3Config(ObjectiveConfig):
    """MoCo v3's options (``r900ssl/configs/objective/moco_v3.yaml``); ``None`` takes the encoder family's
    paper value."""

    owner = "moco_v3"

    temperature: float | None = None
    """InfoNCE tau; None: 0.2 for a ViT, 1.0 for a ResNet (MoCo v3 CONFIG.md)"""
    momentum: float = 0.99
    """base momentum m0 of the key encoder, raised to 1 by a per-step cosine (--moco-m-cos)"""
    hidden_dim: int = 4096
    """hidden width of the projector and predictor MLPs (--moco-mlp-dim)"""
    out_dim: int = 256
    """output dimension of projector and predictor (--moco-dim)"""
    projector_layers: int | None = None
    """projector depth; None: 3 for a ViT, 2 for a ResNet (MoCo v3 Sec. 4)"""
    predictor_layers: int = 2
    """predictor depth (MoCo v3 Sec. 4)"""
    predictor_last_bn: bool | None = None
    """BatchNorm on the predictor output; None: on for a ViT, off for a ResNet (MoCo v3's builder)"""
    freeze_patch_embed: bool = True
    """ViT: a random, frozen patch projection (MoCo v3 Sec. 4.2's stability trick, --stop-grad-conv1)"""
    fixed_pos_embed: bool = True
    """ViT: a frozen 2-D sin-cos position embedding, as MoCo v3's ViTs"""
    keep_weights: bool = False
    """freeze the patch and position embeddings as loaded (continued pre-training) instead of re-drawing them"""

    def __post_init__(self) -> None:
        if self.temperature is not None and not self.temperature > 0:
            raise ConfigError(f"temperature must be > 0, got {self.temperature}")
        if not 0.0 <= self.momentum <= 1.0:
            raise ConfigError(f"momentum must be in [0, 1], got {self.momentum}")
        for name in ("hidden_dim", "out_dim", "predictor_layers"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")


@OBJECTIVES.register("moco_v3")
class MoCoV3(Objective):
    """MoCo v3 on a ViT or ResNet encoder (options: :class:`MoCoV3Config`).

    Under DDP each rank's keys are gathered (no gradient) so the negatives are the global batch; the
    trainer converts BatchNorm to SyncBatchNorm on multi-GPU runs (``trainer.sync_batchnorm``), as
    MoCo v3 does for its MLPs and ResNets.
    """

    name = "moco_v3"
    views = "moco_v3"
    num_views = 2
    config_class = MoCoV3Config

    def __init__(self, encoder: nn.Module, **options):
        cfg = MoCoV3Config.from_dict(options)
        super().__init__(encoder, cfg)
        defaults = _VIT_DEFAULTS if self.is_vit else _RESNET_DEFAULTS
        self.temperature = float(defaults["temperature"] if cfg.temperature is None else cfg.temperature)
        self.base_momentum = float(cfg.momentum)
        # the current m of the cosine schedule; a buffer so that a resumed run logs the same value
        self.register_buffer("momentum", torch.tensor(float(cfg.momentum)))
        n_proj = int(defaults["projector_layers"] if cfg.projector_layers is None else cfg.projector_layers)
        last_bn = bool(defaults["predictor_last_bn"] if cfg.predictor_last_bn is None else cfg.predictor_last_bn)
        if self.is_vit:
            if cfg.freeze_patch_embed:
                freeze_patch_embedding(encoder.backbone, reinit=not cfg.keep_weights)
            if cfg.fixed_pos_embed:
                fix_sincos_pos_embed(encoder.backbone, reinit=not cfg.keep_weights)
        self.projector = moco_mlp(n_proj, encoder.feature_dim, cfg.hidden_dim, cfg.out_dim)
        self.predictor = moco_mlp(cfg.predictor_layers, cfg.out_dim, cfg.hidden_dim, cfg.out_dim, last_bn=last_bn)
        self.momentum_encoder = frozen_copy(self.encoder)
        self.momentum_projector = frozen_copy(self.projector)

    def param_groups(self, weight_decay: float) -> list[dict]:
        """ViT: weight decay on every trainable parameter, as MoCo v3's AdamW over ``model.parameters()``;
        ResNet: the default (no decay and no LARS adaptation for biases and BN, as MoCo v3's LARS)."""
        if not self.is_vit:
            return super().param_groups(weight_decay)
        return [{"params": [p for p in self.parameters() if p.requires_grad], "weight_decay": weight_decay}]

    def queries(self, images: torch.Tensor) -> torch.Tensor:
        return self.predictor(self.projector(self.encoder(images)))

    @torch.no_grad()
    def keys(self, images: torch.Tensor) -> torch.Tensor:
        return self.momentum_projector(self.momentum_encoder(images))

    def training_step(self, batch: dict, step: int) -> dict[str, torch.Tensor]:
        x1, x2 = self.check_views(batch)
        size = getattr(self.encoder, "image_size", None)
        if self.is_vit and size and (tuple(x1.shape[-2:]) != (size, size) or x1.shape != x2.shape):
            raise DataError(
                f"MoCo v3 views of size {tuple(x1.shape[-2:])} and {tuple(x2.shape[-2:])} do not match "
                f"the ViT input size ({size}, {size})"
            )
        # Two separate passes, as MoCo v3: each view's BatchNorm statistics are its own.
        q1, q2 = self.queries(x1), self.queries(x2)
        k1, k2 = self.keys(x1), self.keys(x2)
        loss = infonce_loss(q1, k2, self.temperature) + infonce_loss(q2, k1, self.temperature)
        return {"loss": loss, "momentum": self.momentum.clone()}

    @torch.no_grad()
    def on_step_end(self, step: int, max_steps: int) -> None:
        # MoCo v3 updates the momentum encoder at the start of iteration i with m(i); doing it at the end
        # of iteration ``step`` for the next one uses m(step + 1) on the same weights.
        m = cosine_momentum(step + 1, max_steps, self.base_momentum)
        self.momentum.fill_(m)
        target, source = paired_parameters(
            [self.encoder, self.projector], [self.momentum_encoder, self.momentum_projector]
        )
        ema_update(target, source, m)


register_objective_schema(MoCoV3Config)
