"""MAE: masked autoencoding (He et al., "Masked Autoencoders Are Scalable Vision Learners", CVPR 2022).

R900 Sec. III-B, Eq. (2): mask random patches of a frame, encode the visible ones with the ViT, and
reconstruct the missing pixels with a lightweight decoder; the loss is the squared error on the masked
patches only. Defaults are MAE's (Sec. 3 and App. A.1): mask ratio 0.75, normalised-pixel targets, a
decoder of 8 blocks of width 512 with 16 heads, fixed 2-D sin-cos position embeddings in encoder and
decoder. MAE's optimiser (AdamW, betas 0.9/0.95, weight decay 0.05, base lr 1.5e-4 x batch/256, 40
warm-up epochs) is the trainer's configuration; R900 keeps it except for the learning rate (1e-5).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from timm.models.vision_transformer import Block
from torch import nn

from r900ssl.encoders.posembed import fix_sincos_pos_embed, sincos_pos_embed_2d
from r900ssl.errors import ConfigError, DataError
from r900ssl.objectives import OBJECTIVES
from r900ssl.objectives.base import Objective, ObjectiveConfig, register_objective_schema
from r900ssl.objectives.losses import mae_loss, patchify, random_masking


class MAEDecoder(nn.Module):
    """MAE's decoder: embed visible tokens, insert mask tokens, add fixed positions, ViT blocks, predict pixels."""

    def __init__(
        self,
        embed_dim: int,
        grid: tuple[int, int],
        patch_size: int,
        num_prefix: int,
        dim: int = 512,
        depth: int = 8,
        num_heads: int = 16,
        mlp_ratio: float = 4.0,
        in_chans: int = 3,
    ):
        super().__init__()
        if dim % num_heads:
            raise ConfigError(f"decoder_dim {dim} is not divisible by decoder_heads {num_heads}")
        self.num_prefix = num_prefix
        self.embed = nn.Linear(embed_dim, dim)
        self.mask_token = nn.Parameter(torch.zeros(1, 1, dim))
        self.register_buffer("pos_embed", sincos_pos_embed_2d(dim, grid, num_prefix), persistent=False)
        self.blocks = nn.Sequential(
            *[Block(dim, num_heads, mlp_ratio, qkv_bias=True, norm_layer=_layer_norm) for _ in range(depth)]
        )
        self.norm = _layer_norm(dim)
        self.pred = nn.Linear(dim, patch_size * patch_size * in_chans)
        nn.init.normal_(self.mask_token, std=0.02)
        self.apply(_init_like_mae)

    def forward(self, tokens: torch.Tensor, ids_restore: torch.Tensor) -> torch.Tensor:
        """``tokens`` ``(B, P + L_keep, D)`` from the encoder -> pixel predictions ``(B, L, p*p*C)``."""
        x = self.embed(tokens)
        prefix, visible = x[:, : self.num_prefix], x[:, self.num_prefix :]
        b, length = ids_restore.shape
        masked = self.mask_token.expand(b, length - visible.shape[1], -1).to(visible.dtype)
        x = torch.cat([visible, masked], dim=1)
        x = torch.gather(x, 1, ids_restore.unsqueeze(-1).expand(-1, -1, x.shape[-1]))
        x = torch.cat([prefix, x], dim=1) + self.pos_embed.to(x.dtype)
        x = self.norm(self.blocks(x))
        return self.pred(x[:, self.num_prefix :])


def _layer_norm(dim: int, **kwargs) -> nn.LayerNorm:
    return nn.LayerNorm(dim, eps=1.0e-6, **kwargs)


def _init_like_mae(m: nn.Module) -> None:
    # MAE initialises every Linear with xavier_uniform (it follows the official JAX ViT).
    if isinstance(m, nn.Linear):
        nn.init.xavier_uniform_(m.weight)
        if m.bias is not None:
            nn.init.zeros_(m.bias)
    elif isinstance(m, nn.LayerNorm):
        nn.init.ones_(m.weight)
        nn.init.zeros_(m.bias)


@dataclass
class MAEConfig(ObjectiveConfig):
    """MAE's options (``r900ssl/configs/objective/mae.yaml``). ViT encoders only."""

    owner = "mae"

    mask_ratio: float = 0.75
    """fraction of patches removed per image (MAE Sec. 4.1: 75 %, so 25 % are encoded)"""
    norm_pix_loss: bool = True
    """target = each patch normalised by its own mean and std (MAE Tab. 1d, the released default)"""
    decoder_dim: int = 512
    """decoder width (MAE Tab. 1b)"""
    decoder_depth: int = 8
    """decoder blocks (MAE Tab. 1a)"""
    decoder_heads: int = 16
    """decoder attention heads (MAE's models_mae.py)"""
    decoder_mlp_ratio: float = 4.0
    """decoder MLP hidden size / width (a standard ViT block)"""
    fixed_pos_embed: bool = True
    """a frozen 2-D sin-cos position embedding in the encoder, as MAE's ViT"""
    keep_weights: bool = False
    """freeze the position embedding as loaded (continued pre-training) instead of sin-cos"""

    def __post_init__(self) -> None:
        if not 0.0 <= self.mask_ratio < 1.0:
            raise ConfigError(f"mask_ratio must be in [0, 1), got {self.mask_ratio}")
        if int(self.decoder_dim) % int(self.decoder_heads):
            raise ConfigError(f"decoder_dim {self.decoder_dim} is not divisible by decoder_heads {self.decoder_heads}")


@OBJECTIVES.register("mae")
class MAE(Objective):
    """Masked autoencoder around a timm ViT encoder; only the encoder is kept after pre-training.

    >>> from r900ssl.encoders import build_encoder  # doctest: +SKIP
    >>> mae = MAE(build_encoder("vit_small"))  # doctest: +SKIP
    >>> mae.training_step({"views": [images]}, step=0)["loss"]  # doctest: +SKIP
    """

    name = "mae"
    views = "mae"
    num_views = 1
    config_class = MAEConfig

    def __init__(self, encoder: nn.Module, **options):
        cfg = MAEConfig.from_dict(options)
        super().__init__(encoder, cfg)
        if not self.is_vit:
            raise ConfigError(
                f"objective 'mae' needs a ViT encoder, got {getattr(encoder, 'name', type(encoder).__name__)!r}"
            )
        backbone = encoder.backbone
        self.mask_ratio = float(cfg.mask_ratio)
        self.norm_pix_loss = bool(cfg.norm_pix_loss)
        self.patch_size = int(encoder.patch_size)
        self.grid = tuple(int(g) for g in backbone.patch_embed.grid_size)
        self.num_prefix = int(backbone.num_prefix_tokens)
        if cfg.fixed_pos_embed:
            fix_sincos_pos_embed(backbone, reinit=not cfg.keep_weights)
        self.decoder = MAEDecoder(
            backbone.embed_dim,
            self.grid,
            self.patch_size,
            num_prefix=1 if backbone.cls_token is not None else 0,
            dim=cfg.decoder_dim,
            depth=cfg.decoder_depth,
            num_heads=cfg.decoder_heads,
            mlp_ratio=cfg.decoder_mlp_ratio,
        )

    def encode_visible(
        self, images: torch.Tensor, generator: torch.Generator | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Encode the kept 25 % of the patches: ``(tokens (B, 1 + L_keep, D), mask (B, L), ids_restore)``.

        Follows timm's ``VisionTransformer.forward_features`` but removes patches after the position
        embedding is added and before the blocks, as MAE's ``forward_encoder``. Register tokens, if the
        backbone has any, run through the blocks and are dropped before the decoder.
        """
        bb = self.encoder.backbone
        expected = (self.grid[0] * self.patch_size, self.grid[1] * self.patch_size)
        if tuple(images.shape[-2:]) != expected:
            raise DataError(f"MAE view has size {tuple(images.shape[-2:])}, the ViT expects {expected}")
        x = bb.patch_embed(images)
        x = x.flatten(1, 2) if x.ndim == 4 else x  # dynamic_img_size ViTs return NHWC
        pos = bb.pos_embed
        n_pos_prefix = 0 if bb.no_embed_class else self.num_prefix
        if pos is not None:
            x = x + pos[:, n_pos_prefix:]
        x, mask, ids_restore = random_masking(x, self.mask_ratio, generator)
        prefix = [t for t in (bb.cls_token, getattr(bb, "reg_token", None)) if t is not None]
        if prefix:
            p = torch.cat(prefix, dim=1)
            if pos is not None and n_pos_prefix:
                p = p + pos[:, :n_pos_prefix]
            x = torch.cat([p.expand(x.shape[0], -1, -1), x], dim=1)
        x = bb.norm_pre(bb.pos_drop(x))
        x = bb.norm(bb.blocks(x))
        keep_prefix = 1 if bb.cls_token is not None else 0
        x = torch.cat([x[:, :keep_prefix], x[:, self.num_prefix :]], dim=1)
        return x, mask, ids_restore

    def reconstruct(
        self, images: torch.Tensor, generator: torch.Generator | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Pixel predictions ``(B, L, p*p*3)`` for every patch and the mask ``(B, L)`` (1 = masked)."""
        tokens, mask, ids_restore = self.encode_visible(images, generator)
        return self.decoder(tokens, ids_restore), mask

    def training_step(self, batch: dict, step: int) -> dict[str, torch.Tensor]:
        (images,) = self.check_views(batch)
        pred, mask = self.reconstruct(images)
        loss = mae_loss(pred, patchify(images, self.patch_size), mask, norm_pix=self.norm_pix_loss)
        return {"loss": loss, "mask_ratio": mask.mean().detach()}


register_objective_schema(MAEConfig)
