"""What FullGrad explains: a differentiable ``pixels -> scalar`` for one frame of an observation.

A :class:`SaliencySetup` bundles the scalar function of the (normalised) current frame, the module
whose bias layers FullGrad uses (the vision part), and how to map a map at the model's input back to
frame pixels. Each policy head builds its own with ``Policy.saliency_target(obs, component, **kw)``
from its own forward pass (see ``r900ssl.policies``); a bare encoder uses :func:`encoder_setup`, which
explains the L2 norm of its feature vector.

``component`` is an action component index (0..4 of ``[x, y, z, yaw, gripper]``) or ``None`` for the
L2 norm of the model's output vector.

>>> component_indices("yaw")
[3]
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from r900ssl.errors import ConfigError
from r900ssl.spec import ACTION_DIM

COMPONENTS = ("x", "y", "z", "yaw", "gripper")


@dataclass
class SaliencySetup:
    """``model(pixels) -> (B,)``, the scalar explained; ``pixels`` the model input for one frame."""

    model: nn.Module  # pixels (B, 3, h, w) -> (B,) scalar
    pixels: Tensor  # (1, 3, h, w), what the model is differentiated at
    layers_from: nn.Module  # FullGrad collects the bias layers of this module
    num_prefix_tokens: int
    to_frame: Callable[[Tensor], Tensor]  # (B, h, w) map -> (B, H, W) map on the frame
    describe: str  # one line: what scalar is explained


def component_indices(component: str | int) -> list[int | None]:
    """``all`` -> the 5 action components; a name or index -> that one; ``norm`` -> the L2 norm."""
    if component == "all":
        return list(range(ACTION_DIM))
    if component == "norm":
        return [None]
    if isinstance(component, str) and component in COMPONENTS:
        return [COMPONENTS.index(component)]
    if isinstance(component, int) and 0 <= component < ACTION_DIM:
        return [component]
    raise ConfigError(f"unknown component {component!r}; choices: all, norm, {', '.join(COMPONENTS)}, 0..4")


class Select(nn.Module):
    """``pixels -> fn(pixels)[:, index]``, or the L2 norm over dim 1 when ``index`` is None."""

    def __init__(self, fn: Callable[[Tensor], Tensor], index: int | None):
        super().__init__()
        self.fn, self.index = fn, index

    def forward(self, pixels: Tensor) -> Tensor:
        out = self.fn(pixels)
        return out.norm(dim=1) if self.index is None else out[:, self.index]


def resize_to(size: tuple[int, int]) -> Callable[[Tensor], Tensor]:
    """A ``to_frame`` that resizes ``(B, h, w)`` maps bilinearly to ``size`` (no-op when equal)."""

    def to_frame(maps: Tensor) -> Tensor:
        if tuple(maps.shape[-2:]) == size:
            return maps
        return F.interpolate(maps[:, None], size=size, mode="bilinear", align_corners=False)[:, 0]

    return to_frame


def paste_centre(size: tuple[int, int], crop: int) -> Callable[[Tensor], Tensor]:
    """A ``to_frame`` that places ``(B, crop, crop)`` maps of a centre crop into zero ``size`` frames."""
    h, w = size
    top, left = (h - crop) // 2, (w - crop) // 2

    def to_frame(maps: Tensor) -> Tensor:
        full = maps.new_zeros(maps.shape[0], h, w)
        full[:, top : top + crop, left : left + crop] = maps
        return full

    return to_frame


def encoder_setup(encoder: nn.Module, frame: np.ndarray) -> SaliencySetup:
    """A bare :class:`r900ssl.encoders.Encoder`: explain the L2 norm of its feature vector."""
    pixels = encoder.preprocess(torch.as_tensor(frame)[None])
    return SaliencySetup(
        model=Select(encoder, None),
        pixels=pixels,
        layers_from=encoder,
        num_prefix_tokens=int(getattr(encoder.backbone, "num_prefix_tokens", 0)),
        to_frame=resize_to(frame.shape[:2]),
        describe=f"L2 norm of the {encoder.name} feature vector",
    )
