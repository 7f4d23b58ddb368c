"""The :class:`Encoder`: a timm backbone plus what a caller needs to feed it (input size, normalisation).

R900 (Sec. IV-C) pre-trains ViT-B/16, ViT-S/16, ResNet50 and ResNet18 with MAE, MoCo v3 and DINO and then
trains policy heads on the frozen features. Every one of those encoders is a timm model with its
classifier removed (``num_classes=0``), so ``forward`` returns the pooled feature vector.

>>> import torch
>>> from r900ssl.encoders import build_encoder
>>> enc = build_encoder("resnet_tiny")
>>> enc(enc.preprocess(torch.zeros(2, 64, 64, 3, dtype=torch.uint8))).shape
torch.Size([2, 128])
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from r900ssl.errors import DataError, R900Error

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class Encoder(nn.Module):
    """A timm backbone without classifier, with its input size and normalisation statistics.

    Attributes:
        backbone: the timm model (``num_classes=0``); its ``state_dict`` is a plain timm state dict.
        name: the registry name it was built from (``vit_small``, ``resnet18``, ...).
        feature_dim: length of the vector ``forward`` returns.
        image_size: square input side the backbone expects (ViTs are built for it).
        patch_size: ViT patch side; ``None`` for ResNets.
        mean, std: per-channel statistics ``preprocess`` normalises with (ImageNet, as timm).
        build_kwargs: the keyword arguments of ``build_encoder`` that rebuild this architecture.
        timm_name, timm_kwargs: ``timm.create_model(timm_name, **timm_kwargs)`` rebuilds the backbone.
    """

    def __init__(
        self,
        backbone: nn.Module,
        *,
        name: str,
        image_size: int,
        timm_name: str,
        timm_kwargs: dict[str, Any],
        build_kwargs: dict[str, Any],
        mean: tuple[float, float, float] = IMAGENET_MEAN,
        std: tuple[float, float, float] = IMAGENET_STD,
    ):
        super().__init__()
        self.backbone = backbone
        self.name = name
        self.image_size = int(image_size)
        self.feature_dim = int(backbone.num_features)
        self.is_vit = hasattr(backbone, "blocks") and hasattr(backbone, "patch_embed")
        self.patch_size = int(backbone.patch_embed.patch_size[0]) if self.is_vit else None
        self.timm_name = timm_name
        self.timm_kwargs = dict(timm_kwargs)
        self.build_kwargs = dict(build_kwargs)
        self.mean = tuple(float(m) for m in mean)
        self.std = tuple(float(s) for s in std)
        self.register_buffer("_mean", torch.tensor(self.mean).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("_std", torch.tensor(self.std).view(1, 3, 1, 1), persistent=False)
        self.frozen = False

    @property
    def num_tokens(self) -> int | None:
        """Patch tokens per image for ViTs (without prefix tokens); ``None`` for ResNets."""
        if not self.is_vit:
            return None
        return (self.image_size // self.patch_size) ** 2

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """Pooled features ``(B, feature_dim)`` of float images ``(B, 3, H, W)`` normalised by ``preprocess``.

        ViTs return the final-normed class token (timm ``global_pool='token'``, as MoCo v3 and DINO
        evaluate); ResNets the global average pool. A ResNet whose weights are channels_last (the
        trainer converts modules on CUDA, where cuDNN's fastest convolutions take NHWC) gets its images
        in that layout too (a no-op for the views ``BatchAugment`` makes on CUDA).
        """
        if not self.is_vit and self.channels_last:
            images = images.contiguous(memory_format=torch.channels_last)
        return self.backbone(images)

    @property
    def channels_last(self) -> bool:
        """Whether the backbone's stem convolution holds channels_last (NHWC) weights."""
        stem = getattr(self.backbone, "conv1", None)
        weight = getattr(stem, "weight", None)
        return weight is not None and weight.is_contiguous(memory_format=torch.channels_last)

    def forward_tokens(self, images: torch.Tensor) -> torch.Tensor:
        """All final-normed ViT tokens ``(B, 1 + N, D)`` (class token first); ResNets have none."""
        if not self.is_vit:
            raise R900Error(f"encoder {self.name!r} is a ResNet and has no tokens; use forward()")
        return self.backbone.forward_features(images)

    def preprocess(self, images: torch.Tensor | np.ndarray) -> torch.Tensor:
        """uint8 images, ``(B, H, W, 3)`` or ``(B, 3, H, W)`` (or one image without B), to normalised floats.

        Resizes (bilinear, antialiased) to ``image_size`` when the frames have another size and moves
        the result to the encoder's device.
        """
        x = torch.as_tensor(images)
        if x.dtype != torch.uint8:
            raise DataError(f"preprocess expects uint8 images, got dtype {x.dtype}")
        if x.ndim == 3:
            x = x.unsqueeze(0)
        if x.ndim != 4 or 3 not in (x.shape[1], x.shape[-1]):
            raise DataError(f"preprocess expects (B,H,W,3) or (B,3,H,W) images, got shape {tuple(x.shape)}")
        if x.shape[-1] == 3 and x.shape[1] != 3:
            x = x.permute(0, 3, 1, 2)
        x = x.to(self._mean.device, non_blocking=True).float().div_(255.0)
        if x.shape[-2:] != (self.image_size, self.image_size):
            x = F.interpolate(x, size=(self.image_size, self.image_size), mode="bilinear", antialias=True)
        return (x - self._mean) / self._std

    def freeze(self) -> Encoder:
        """Frozen = no gradients AND eval mode, kept through later ``.train()`` calls (BatchNorm stats!)."""
        self.frozen = True
        for p in self.parameters():
            p.requires_grad_(False)
        return self.train(False)

    def train(self, mode: bool = True) -> Encoder:
        return super().train(mode and not self.frozen)

    def extra_repr(self) -> str:
        return f"name={self.name!r}, feature_dim={self.feature_dim}, image_size={self.image_size}"
