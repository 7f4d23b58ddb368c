"""The observation encoder of Diffusion Policy's CNN hybrid: ResNet18 with GroupNorm + spatial softmax.

Chi et al. 2023, Sec. IV-B ("visual encoder"): a ResNet-18 trained end-to-end from scratch, its
BatchNorm layers replaced by GroupNorm (BatchNorm and the EMA of the weights do not mix), its global
average pool replaced by a spatial softmax, and a random crop during training. The hybrid workspace
builds this with robomimic's ``VisualCore`` (``ResNet18Conv`` -> ``SpatialSoftmax(num_kp=32)`` ->
``Linear(64, 64)``), and concatenates the low-dimensional observations (our 5-D proprio) unchanged.

Here the backbone comes from :func:`r900ssl.encoders.build_encoder` (default ``resnet18``, untrained)
so any registered CNN or ViT can be used as the vision net; a ViT's patch tokens are laid out on the
patch grid and pooled the same way.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch.nn.modules.batchnorm import _BatchNorm

from r900ssl.errors import ConfigError, DataError

FEATURE_ACTIVATIONS = ("relu", "none")
PIXEL_NORMS = ("range", "encoder")


def group_norm_groups(num_channels: int, channels_per_group: int = 16) -> int:
    """Diffusion Policy's ``num_groups = C // 16``; for layers where that does not divide ``C`` (or is 0)
    the largest divisor of ``C`` not above it (at least 1) is used, so narrow CPU nets still build."""
    groups = max(1, num_channels // channels_per_group)
    while num_channels % groups:
        groups -= 1
    return groups


def replace_batchnorm_with_groupnorm(module: nn.Module) -> nn.Module:
    """Replace every ``BatchNorm2d`` below ``module`` (in place) by ``GroupNorm(C // 16, C)``.

    The GroupNorm's affine weight/bias start at 1/0 as a fresh BatchNorm's would. A timm
    ``BatchNormAct2d`` (norm + activation in one module) keeps its activation after the GroupNorm.
    Returns ``module`` for chaining.
    """
    for name, child in list(module.named_children()):
        if isinstance(child, _BatchNorm):
            if child.weight is not None and child.weight.dim() != 1:
                raise ConfigError(
                    f"cannot replace {type(child).__name__} {name!r}: expected a 1-D affine weight"
                )
            norm = nn.GroupNorm(group_norm_groups(child.num_features), child.num_features, eps=child.eps)
            act = getattr(child, "act", None)
            drop = getattr(child, "drop", None)
            extra = [m for m in (drop, act) if isinstance(m, nn.Module) and not isinstance(m, nn.Identity)]
            setattr(module, name, nn.Sequential(norm, *extra) if extra else norm)
        else:
            replace_batchnorm_with_groupnorm(child)
    return module


class SpatialSoftmax(nn.Module):
    """Spatial soft-argmax keypoints (Levine et al. 2016; robomimic's ``SpatialSoftmax``).

    A 1x1 conv maps the ``C``-channel feature map to ``num_kp`` heat maps; a softmax over the ``h x w``
    positions of each gives a distribution whose expected ``(x, y)`` in ``[-1, 1]^2`` is one keypoint.
    ``(B, C, h, w) -> (B, 2 * num_kp)``.
    """

    def __init__(self, in_channels: int, num_kp: int = 32, temperature: float = 1.0):
        super().__init__()
        self.keypoints = nn.Conv2d(in_channels, num_kp, kernel_size=1)
        self.temperature = temperature
        self.num_kp = num_kp

    def forward(self, features: Tensor) -> Tensor:
        heat = self.keypoints(features)
        b, k, h, w = heat.shape
        attention = F.softmax(heat.reshape(b, k, h * w) / self.temperature, dim=-1)
        ys, xs = torch.meshgrid(
            torch.linspace(-1, 1, h, device=heat.device, dtype=heat.dtype),
            torch.linspace(-1, 1, w, device=heat.device, dtype=heat.dtype),
            indexing="ij",
        )
        grid = torch.stack([xs.reshape(-1), ys.reshape(-1)], dim=-1)  # (h*w, 2)
        return (attention @ grid).reshape(b, 2 * k)


def crop_size(image_size: int, crop_ratio: float, multiple: int = 1) -> int:
    """Side of the random crop: ``round(image_size * crop_ratio)`` (the original: 76 of 84 px), rounded
    down to a ``multiple`` (a ViT's patch size)."""
    if not 0 < crop_ratio <= 1:
        raise ConfigError(f"crop_ratio must be in (0, 1], got {crop_ratio}")
    crop = max(1, round(image_size * crop_ratio))
    crop -= crop % multiple
    if crop < 1:
        raise ConfigError(
            f"a {image_size}px frame with crop_ratio {crop_ratio} is smaller than one {multiple}px patch"
        )
    return crop


class CropRandomizer(nn.Module):
    """Random ``crop x crop`` crop per image in training, the centre crop in evaluation (the hybrid
    workspace's ``eval_fixed_crop=True``). ``(B, 3, H, W) -> (B, 3, crop, crop)``."""

    def __init__(self, crop: int):
        super().__init__()
        self.crop = crop

    def forward(self, images: Tensor) -> Tensor:
        _, _, h, w = images.shape
        if self.crop > min(h, w):
            raise DataError(f"crop size {self.crop} is larger than the {h}x{w} frames")
        if not self.training:
            top, left = (h - self.crop) // 2, (w - self.crop) // 2
            return images[:, :, top : top + self.crop, left : left + self.crop]
        tops = torch.randint(0, h - self.crop + 1, (images.shape[0],)).tolist()
        lefts = torch.randint(0, w - self.crop + 1, (images.shape[0],)).tolist()
        return torch.stack(
            [img[:, t : t + self.crop, l : l + self.crop] for img, t, l in zip(images, tops, lefts)]
        )


class DiffusionObsEncoder(nn.Module):
    """``(images uint8 (B,H,W,3), proprio (B,5)) -> (B, feature_dim + proprio_dim)`` for one time step.

    Args:
        encoder: an :class:`r900ssl.encoders.Encoder` (its ``.backbone`` is used up to the last
            feature map; its ``mean``/``std`` normalise the pixels).
        image_size: side of the (square) frames the policy is given.
        crop_ratio: side of the random crop relative to the frame (the original: 76 / 84); ``1`` = no crop.
        pool: ``spatial_softmax`` (the original hybrid) or ``avg`` (global average pool, DP's non-hybrid
            "CNN" image policy).
        num_kp: keypoints of the spatial softmax.
        feature_dim: output size of the linear layer after pooling (robomimic ``feature_dimension``).
        group_norm: replace the backbone's BatchNorm by GroupNorm (the original: ``True``).
        feature_activation: ``relu`` (robomimic's ObservationEncoder default, which the hybrid uses) or
            ``none``, applied to the image feature before the proprio is concatenated.
        pixel_norm: ``range`` maps pixels to [-1, 1] (Diffusion Policy's range normaliser on [0, 1]
            images: the reference); ``encoder`` uses the encoder's mean/std (a frozen pre-trained
            encoder wants the statistics it was trained with).
        freeze: keep a pre-trained backbone fixed (``requires_grad=False`` and eval mode; its
            BatchNorm statistics stay as trained, so ``group_norm`` must be off). The original trains
            the backbone end-to-end (``False``); pooling and projection always train.
    """

    def __init__(
        self,
        encoder: nn.Module,
        image_size: int,
        crop_ratio: float = 76 / 84,
        pool: str = "spatial_softmax",
        num_kp: int = 32,
        feature_dim: int = 64,
        group_norm: bool = True,
        proprio_dim: int = 5,
        freeze: bool = False,
        feature_activation: str = "relu",
        pixel_norm: str = "range",
    ):
        super().__init__()
        if feature_activation not in FEATURE_ACTIVATIONS:
            raise ConfigError(
                f"unknown feature_activation {feature_activation!r}; choices: {', '.join(FEATURE_ACTIVATIONS)}"
            )
        if pixel_norm not in PIXEL_NORMS:
            raise ConfigError(f"unknown pixel_norm {pixel_norm!r}; choices: {', '.join(PIXEL_NORMS)}")
        # robomimic's ObservationEncoder applies its feature_activation (default ReLU) to every output
        # of an observation net (the image feature), not to the low-dimensional keys.
        self.activation = nn.ReLU() if feature_activation == "relu" else nn.Identity()
        self.pixel_norm = pixel_norm
        self.backbone = encoder.backbone
        if freeze and group_norm:
            raise ConfigError(
                "group_norm=true would replace the BatchNorm of the frozen encoder by untrained GroupNorm; "
                "set group_norm=false to keep a frozen encoder, or encoder.freeze=false to train it"
            )
        if group_norm:
            replace_batchnorm_with_groupnorm(self.backbone)
        self.frozen = bool(freeze)
        if self.frozen:
            self.backbone.requires_grad_(False)
        self.register_buffer(
            "mean",
            torch.as_tensor(getattr(encoder, "mean", (0.485, 0.456, 0.406)), dtype=torch.float32).reshape(
                1, 3, 1, 1
            ),
            persistent=False,
        )
        self.register_buffer(
            "std",
            torch.as_tensor(getattr(encoder, "std", (0.229, 0.224, 0.225)), dtype=torch.float32).reshape(
                1, 3, 1, 1
            ),
            persistent=False,
        )
        crop = crop_size(image_size, crop_ratio, int(getattr(encoder, "patch_size", None) or 1))
        self.crop = CropRandomizer(crop) if crop < image_size else nn.Identity()
        self.image_size = image_size
        self.num_prefix_tokens = int(getattr(self.backbone, "num_prefix_tokens", 0))
        channels = int(self.backbone.num_features)
        was_training = self.backbone.training
        self.backbone.eval()  # a probe forward must not touch BatchNorm statistics
        with torch.no_grad():
            grid = self.feature_map(torch.zeros(1, 3, crop, crop)).shape[-2:]
        self.backbone.train(was_training and not self.frozen)
        if pool == "spatial_softmax" and grid[0] * grid[1] < 2:
            # A softmax over one position is constant: the image would not influence the policy.
            raise ConfigError(
                f"spatial_softmax needs a feature map larger than 1x1, but the {crop}px crop gives "
                f"{grid[0]}x{grid[1]}; use a larger image_size or pool=avg"
            )
        self.feature_grid = tuple(int(g) for g in grid)
        if pool == "spatial_softmax":
            self.pool = nn.Sequential(SpatialSoftmax(channels, num_kp), nn.Linear(2 * num_kp, feature_dim))
        elif pool == "avg":
            self.pool = nn.Sequential(nn.AdaptiveAvgPool2d(1), nn.Flatten(), nn.Linear(channels, feature_dim))
        else:
            raise ConfigError(f"unknown pool {pool!r}; choices: avg, spatial_softmax")
        self.image_feature_dim = feature_dim
        self.proprio_dim = proprio_dim
        self.out_dim = feature_dim + proprio_dim

    def train(self, mode: bool = True) -> DiffusionObsEncoder:
        super().train(mode)
        if self.frozen:
            self.backbone.eval()  # frozen = no gradients AND fixed BatchNorm statistics
        return self

    def normalize_pixels(self, images: Tensor) -> Tensor:
        """uint8 ``(B,H,W,3)`` -> cropped float ``(B,3,h,w)``: in [-1, 1] (``pixel_norm=range``) or
        normalised with the encoder's statistics (``pixel_norm=encoder``)."""
        if images.dim() != 4 or images.shape[-1] != 3:
            raise DataError(f"expected frames of shape (B, H, W, 3), got {tuple(images.shape)}")
        if tuple(images.shape[1:3]) != (self.image_size, self.image_size):
            raise DataError(
                f"frames are {images.shape[1]}x{images.shape[2]}, the policy was built for "
                f"{self.image_size}x{self.image_size} (image_size)"
            )
        x = images.permute(0, 3, 1, 2).float() / 255.0
        if self.pixel_norm == "range":
            return self.crop(x) * 2.0 - 1.0
        return (self.crop(x) - self.mean) / self.std

    def feature_map(self, pixels: Tensor) -> Tensor:
        """Normalised pixels -> the backbone's last feature map ``(B, C, h, w)`` (ViT tokens on the grid)."""
        feats = self.backbone.forward_features(pixels)
        if feats.dim() == 3:  # ViT: (B, prefix + h*w, D) -> (B, D, h, w)
            tokens = feats[:, self.num_prefix_tokens :]
            side = round(tokens.shape[1] ** 0.5)
            if side * side != tokens.shape[1]:
                raise DataError(f"cannot lay {tokens.shape[1]} patch tokens on a square grid")
            feats = tokens.transpose(1, 2).reshape(tokens.shape[0], -1, side, side)
        return feats

    def encode_pixels(self, pixels: Tensor) -> Tensor:
        """Normalised, cropped pixels ``(B,3,h,w)`` -> image features ``(B, feature_dim)``."""
        return self.activation(self.pool(self.feature_map(pixels)))

    def forward(self, images: Tensor, proprio: Tensor) -> Tensor:
        return torch.cat([self.encode_pixels(self.normalize_pixels(images)), proprio], dim=-1)
