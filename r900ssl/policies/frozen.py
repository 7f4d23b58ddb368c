"""The image encoder inside a policy: frozen (the paper's protocol) or fine-tuned (the "BC" baseline).

R900 (Sec. IV-C) trains BC-GMM on *frozen* pre-trained encoders. Frozen means two things, and both
matter: no parameter receives gradients (``requires_grad=False``) **and** the encoder stays in eval mode,
so BatchNorm running statistics are never updated and dropout / drop-path are off. A plain
``requires_grad_(False)`` leaves BatchNorm updating its statistics whenever the parent policy is put in
``train()`` mode, which silently changes the "frozen" features. :class:`PolicyEncoder` keeps the
encoder in eval mode through any later ``train()`` call on the policy.

The end-to-end baseline "BC" of Table VII is the same head with a ResNet18 trained from scratch:
``encoder.freeze=false encoder.checkpoint=null``.

The encoder spec a policy config carries::

    {"name": "resnet18", "checkpoint": "/path/weights.pt" | None, "freeze": True, "kwargs": {...}}

``kwargs`` are ``build_encoder`` keyword arguments; after building they are replaced by the encoder's
resolved ``build_kwargs``, so a policy checkpoint rebuilds the same architecture without the file.
"""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np
import torch
from torch import nn

from r900ssl.errors import ConfigError


def encoder_spec(spec: dict[str, Any] | None) -> dict[str, Any]:
    """Fill defaults and check the keys of an encoder spec."""
    if spec is None:
        raise ConfigError(
            "the policy needs an encoder spec; expected {'name': ..., 'checkpoint': ..., 'freeze': ...}"
        )
    spec = dict(spec)
    known = {"name", "checkpoint", "freeze", "kwargs"}
    extra = sorted(set(spec) - known)
    if extra:
        raise ConfigError(f"unknown encoder spec key(s) {extra}; choices: {', '.join(sorted(known))}")
    if not spec.get("name"):
        raise ConfigError("the encoder spec has no 'name'; expected e.g. 'resnet_tiny'")
    spec.setdefault("checkpoint", None)
    spec.setdefault("freeze", True)
    spec["kwargs"] = dict(spec.get("kwargs") or {})
    return spec


def freeze_module(module: nn.Module) -> nn.Module:
    """``requires_grad=False`` on every parameter and eval mode (use :class:`PolicyEncoder` to keep it)."""
    for p in module.parameters():
        p.requires_grad_(False)
    return module.eval()


class PolicyEncoder(nn.Module):
    """An :class:`r900ssl.encoders.Encoder` inside a policy; frozen unless ``spec['freeze']`` is false.

    ``train()`` on the parent leaves a frozen encoder in eval mode. The encoder's forward keeps the
    autograd graph to its *input* (saliency methods need it); policies wrap it in ``torch.no_grad()``
    themselves when training on a frozen encoder.
    """

    OUTPUTS = ("pooled", "keypoints", "grid")

    def __init__(self, spec: dict[str, Any], output: str = "pooled"):
        super().__init__()
        from r900ssl.encoders import build_encoder

        if output not in self.OUTPUTS:
            raise ConfigError(f"unknown encoder output {output!r}; choices: {', '.join(self.OUTPUTS)}")
        # What encode_uint8 returns (and the feature cache stores): the pooled vector, fixed spatial-
        # softmax keypoints of the token grid (2 C), or the flattened token grid itself (N * C).
        self.output = output

        spec = encoder_spec(spec)
        self.encoder = build_encoder(spec["name"], pretrained=spec["checkpoint"], **spec["kwargs"])
        self.frozen = bool(spec["freeze"])
        if self.frozen:
            freeze_module(self.encoder)
            if hasattr(self.encoder, "freeze"):  # r900ssl Encoder: its own train() then stays in eval too
                self.encoder.freeze()
        self.spec = {**spec, "kwargs": dict(getattr(self.encoder, "build_kwargs", spec["kwargs"]))}

    @property
    def channels(self) -> int:
        """Channels of one grid position (ViT token width, ResNet last-stage channels)."""
        return int(self.encoder.feature_dim)

    @property
    def grid_positions(self) -> int:
        """Positions of the spatial grid: ViT patch tokens, or the ResNet's last feature map (h * w)."""
        if self.encoder.is_vit:
            return int(self.encoder.num_tokens)
        side = -(-self.image_size // 32)  # ResNet stride 32, padded convolutions round up
        return side * side

    @property
    def feature_dim(self) -> int:
        """Length of one frame's ``encode_uint8`` vector for this encoder's ``output``."""
        if self.output == "pooled":
            return int(self.encoder.feature_dim)
        if self.output == "keypoints":
            return 2 * self.channels
        return self.grid_positions * self.channels

    @property
    def image_size(self) -> int:
        return int(self.encoder.image_size)

    def train(self, mode: bool = True) -> PolicyEncoder:
        super().train(mode)
        if self.frozen:
            self.encoder.eval()
        return self

    def preprocess(self, images: torch.Tensor | np.ndarray) -> torch.Tensor:
        """uint8 ``(B, H, W, 3)`` frames -> normalised float ``(B, 3, S, S)`` on the encoder's device."""
        return self.encoder.preprocess(images)

    def grid(self, images: torch.Tensor) -> torch.Tensor:
        """``(B, N, C)`` spatial grid of preprocessed images: ViT patch tokens (no class token), or the
        ResNet's last feature map, row-major."""
        if self.encoder.is_vit:
            tokens = self.encoder.forward_tokens(images)
            return tokens[:, int(getattr(self.encoder.backbone, "num_prefix_tokens", 1)) :]
        fmap = self.encoder.backbone.forward_features(images)
        return fmap.flatten(2).transpose(1, 2)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """Features ``(B, feature_dim)`` of preprocessed images (pooled, keypoints or flattened grid)."""
        if self.output == "pooled":
            return self.encoder(images)
        from r900ssl.policies.readout import keypoints

        grid = self.grid(images)
        return keypoints(grid) if self.output == "keypoints" else grid.flatten(1)

    def encode_uint8(self, frames: torch.Tensor | np.ndarray) -> torch.Tensor:
        """Features of uint8 frames ``(B, H, W, 3)``; no graph when frozen (training on frozen features)."""
        with torch.set_grad_enabled(torch.is_grad_enabled() and not self.frozen):
            return self(self.preprocess(frames))

    def fingerprint(self) -> str:
        """sha256 of the encoder's architecture spec and weights: the feature-cache key."""
        arch = {"name": self.spec["name"], "kwargs": self.spec["kwargs"]}
        if self.output != "pooled":  # pooled keeps the key it always had
            arch["output"] = self.output
        return weights_fingerprint(self.encoder, arch)


def weights_fingerprint(module: nn.Module, arch: dict[str, Any] | None = None) -> str:
    """sha256 over the architecture description and every tensor of ``module.state_dict()`` (sorted)."""
    h = hashlib.sha256(repr(sorted((arch or {}).items())).encode())
    for key, value in sorted(module.state_dict().items()):
        h.update(key.encode())
        t = value.detach().cpu().contiguous()
        h.update(str((tuple(t.shape), str(t.dtype))).encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()
