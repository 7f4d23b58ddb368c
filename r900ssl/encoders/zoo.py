"""The encoder registry ``ENCODERS`` and ``build_encoder``.

Which ViT-S? timm's ``vit_small_patch16_224`` has 6 attention heads (DeiT-S, also DINO's ViT-S/16);
MoCo v3's ViT-S (Chen et al. 2021, Table 1 footnote) has 12 heads of 32 dims. The weights have the same
shapes, only the attention split differs, so a checkpoint loads into either silently. Our ``vit_small``
defaults to **MoCo v3's 12 heads** (the paper's best encoder is MoCo v3 ViT-S); pass ``num_heads=6`` for
timm/DeiT/DINO ViT-S weights. Every experiment config states its ``num_heads`` explicitly.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import timm
from torch import nn

from r900ssl.encoders.encoder import Encoder
from r900ssl.encoders.posembed import POS_EMBEDS, fix_sincos_pos_embed
from r900ssl.encoders.weights import load_backbone_weights, metadata_path, read_metadata
from r900ssl.errors import ConfigError
from r900ssl.registry import Registry

ENCODERS = Registry("encoder")


def _group_norm(channels: int, **kwargs: Any) -> nn.GroupNorm:
    # Diffusion Policy's ResNet swaps BatchNorm for GroupNorm with 16 channels a group.
    return nn.GroupNorm(max(1, channels // 16), channels, **kwargs)


def _timm_backbone(timm_name: str, timm_kwargs: dict[str, Any], extra: dict[str, Any]) -> nn.Module:
    return timm.create_model(timm_name, pretrained=False, num_classes=0, **timm_kwargs, **extra)


def _vit(
    name: str,
    timm_name: str,
    *,
    default_size: int,
    fixed: dict[str, Any],
    image_size: int | None = None,
    num_heads: int | None = None,
    drop_path_rate: float = 0.0,
    pos_embed: str = "learned",
) -> Encoder:
    if pos_embed not in POS_EMBEDS:
        raise ConfigError(f"unknown pos_embed {pos_embed!r} for encoder {name!r}; choices: {', '.join(POS_EMBEDS)}")
    size = int(image_size or default_size)
    timm_kwargs = dict(fixed, img_size=size, drop_path_rate=float(drop_path_rate))
    if num_heads is not None:
        timm_kwargs["num_heads"] = int(num_heads)
    backbone = _timm_backbone(timm_name, timm_kwargs, {})
    if size % backbone.patch_embed.patch_size[0]:
        raise ConfigError(
            f"image_size {size} is not a multiple of the patch size {backbone.patch_embed.patch_size[0]}"
        )
    build = {"image_size": size, "drop_path_rate": float(drop_path_rate)}
    build["num_heads"] = int(backbone.blocks[0].attn.num_heads)
    if pos_embed == "sincos":  # recorded only when asked for: exports of MAE and MoCo v3 hold theirs as weights
        fix_sincos_pos_embed(backbone)
        build["pos_embed"] = pos_embed
    return Encoder(
        backbone, name=name, image_size=size, timm_name=timm_name, timm_kwargs=timm_kwargs, build_kwargs=build
    )


def _resnet(
    name: str,
    timm_name: str,
    *,
    default_size: int,
    fixed: dict[str, Any],
    image_size: int | None = None,
    norm: str = "batch",
    drop_path_rate: float = 0.0,
) -> Encoder:
    norms: dict[str, Callable[[int], nn.Module]] = {"batch": nn.BatchNorm2d, "group": _group_norm}
    if norm not in norms:
        raise ConfigError(f"unknown norm {norm!r} for encoder {name!r}; choices: batch, group")
    size = int(image_size or default_size)
    timm_kwargs = dict(fixed, drop_path_rate=float(drop_path_rate))
    extra = {"norm_layer": norms[norm]} if norm != "batch" else {}
    backbone = _timm_backbone(timm_name, timm_kwargs, extra)
    build = {"image_size": size, "norm": norm, "drop_path_rate": float(drop_path_rate)}
    return Encoder(
        backbone, name=name, image_size=size, timm_name=timm_name, timm_kwargs=timm_kwargs, build_kwargs=build
    )


def _register(name: str, factory: Callable[..., Encoder], timm_name: str, default_size: int, **fixed: Any):
    ENCODERS.register(name)(
        functools.partial(factory, name, timm_name, default_size=default_size, fixed=fixed)
    )


# ViT-S/16, MoCo v3 flavour by default (12 heads); see the module docstring.
_register("vit_small", _vit, "vit_small_patch16_224", 224, num_heads=12)
# ViT-B/16: 12 heads in timm, MAE, MoCo v3 and DINO alike.
_register("vit_base", _vit, "vit_base_patch16_224", 224)
_register("resnet50", _resnet, "resnet50", 224)
_register("resnet18", _resnet, "resnet18", 224)
# CPU smoke variants: a 4-block 192-d ViT with 8-px patches and a narrow one-block-a-stage ResNet, 64 px.
_register("vit_tiny", _vit, "vit_tiny_patch16_224", 64, patch_size=8, depth=4)
_register("resnet_tiny", _resnet, "resnet18", 64, layers=(1, 1, 1, 1), channels=(16, 32, 64, 128))


def build_encoder(name: str, pretrained: str | None = None, **kwargs: Any) -> Encoder:
    """Build the encoder ``name`` (random init) and, if ``pretrained`` is a local path, load its weights.

    Args:
        name: one of ``ENCODERS.names()``.
        pretrained: a local checkpoint in timm, MAE, MoCo v3, DINO, r900ssl-export or r900ssl-run format;
            nothing is ever downloaded.
        **kwargs: ``image_size``, ``drop_path_rate``; ViTs also ``num_heads``; ResNets ``norm``
            (``batch`` | ``group``).

    >>> build_encoder("vit_tiny").feature_dim
    192
    """
    factory = ENCODERS.get(name)
    if pretrained:
        kwargs = _with_export_architecture(name, pretrained, kwargs)
    try:
        encoder = factory(**kwargs)
    except TypeError as err:
        raise ConfigError(f"bad arguments {sorted(kwargs)} for encoder {name!r}: {err}") from None
    if pretrained:
        load_backbone_weights(encoder, pretrained)
    return encoder


# Build arguments that change the architecture but not the shapes of the weights: a checkpoint loads
# "fine" into the wrong one (12-head weights into a 3-head ViT), so an r900ssl export's values must win.
_SHAPE_PRESERVING_KWARGS = ("num_heads", "norm")


def _with_export_architecture(name: str, pretrained: str, kwargs: dict[str, Any]) -> dict[str, Any]:
    """Fill the build arguments an r900ssl export recorded; refuse ones that contradict it."""
    if not metadata_path(pretrained).exists():
        return kwargs  # a foreign (timm/MAE/MoCo v3/DINO) checkpoint: the caller names the architecture
    record = read_metadata(pretrained)
    if record.get("encoder") != name:
        raise ConfigError(f"checkpoint {pretrained!r} holds encoder {record.get('encoder')!r}, not {name!r}")
    recorded = dict(record.get("encoder_kwargs") or {})
    for key in _SHAPE_PRESERVING_KWARGS:
        if key in kwargs and kwargs[key] is not None and key in recorded and kwargs[key] != recorded[key]:
            raise ConfigError(
                f"checkpoint {pretrained!r} was exported with {key}={recorded[key]!r}, "
                f"but {key}={kwargs[key]!r} was asked for"
            )
    filled = dict(kwargs)
    for key in _SHAPE_PRESERVING_KWARGS:
        if key in recorded and filled.get(key) is None:
            filled[key] = recorded[key]
    return filled


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


__all__ = ["ENCODERS", "build_encoder", "count_parameters"]
