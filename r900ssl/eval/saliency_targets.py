"""What FullGrad explains for each kind of model: a differentiable ``image -> scalar`` per policy head.

A :class:`SaliencySetup` bundles the scalar function of the (normalised) current frame, the module
whose bias layers FullGrad uses (the vision part), and how to map a map at the model's input back to
frame pixels. Which scalar:

* ``bc_gmm``: the predicted action of the deterministic low-noise mode (mean of the most probable
  mixture component), normalised action units, component ``k`` of ``[x, y, z, yaw, gripper]``;
* ``diffusion``: the executed first action (step ``n_obs_steps - 1`` of the horizon) of a deterministic
  DDIM sample (``ddim_steps`` steps, eta 0, fixed initial noise from ``seed``) with the EMA nets,
  normalised action units, component ``k``; the previous observation frame is held fixed and only
  the current frame is explained; the map covers the centre crop the policy sees (zero outside);
* a bare encoder: the L2 norm of its feature vector.

A policy class can provide its own ``saliency_setup(obs, component, **kw) -> SaliencySetup``; that
method is used before the adapters here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from r900ssl.errors import ConfigError
from r900ssl.spec import ACTION_DIM

COMPONENTS = ("x", "y", "z", "yaw", "gripper")


@dataclass
class SaliencySetup:
    """``model(pixels) -> (B,)`` for component ``c``; ``pixels`` the model input for one frame."""

    model_for: Callable[[int | None], nn.Module]  # component index (None: L2 norm) -> scalar model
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


class _Select(nn.Module):
    def __init__(self, fn: Callable[[Tensor], Tensor], index: int | None):
        super().__init__()
        self.fn, self.index = fn, index

    def forward(self, pixels: Tensor) -> Tensor:
        out = self.fn(pixels)
        return out.norm(dim=1) if self.index is None else out[:, self.index]


def _resize_to(size: tuple[int, int]) -> Callable[[Tensor], Tensor]:
    def to_frame(maps: Tensor) -> Tensor:
        if tuple(maps.shape[-2:]) == size:
            return maps
        return F.interpolate(maps[:, None], size=size, mode="bilinear", align_corners=False)[:, 0]

    return to_frame


def encoder_setup(encoder: nn.Module, frame: np.ndarray) -> SaliencySetup:
    """A bare :class:`r900ssl.encoders.Encoder`: explain the L2 norm of its feature vector."""
    pixels = encoder.preprocess(torch.as_tensor(frame)[None])
    return SaliencySetup(
        model_for=lambda index: _Select(encoder, None),
        pixels=pixels,
        layers_from=encoder,
        num_prefix_tokens=int(getattr(encoder.backbone, "num_prefix_tokens", 0)),
        to_frame=_resize_to(frame.shape[:2]),
        describe=f"L2 norm of the {encoder.name} feature vector",
    )


def bc_gmm_setup(policy: Any, obs: dict[str, np.ndarray]) -> SaliencySetup:
    from r900ssl.policies.gmm import gmm_mode

    enc = policy.encoder
    frame = obs["top_rgb"][-1]
    pixels = enc.preprocess(torch.as_tensor(np.ascontiguousarray(frame))[None])
    proprio = torch.as_tensor(np.asarray(obs["proprio"][-1], np.float32))[None].to(pixels.device)

    def action(px: Tensor) -> Tensor:
        # The policy's own head path from a feature (its feature/proprio normalisation included).
        feats = enc(px)[:, None]
        means, _, logits = policy.mixture(
            {"feature": feats, "proprio": proprio[:, None].expand(feats.shape[0], -1, -1)}
        )
        return gmm_mode(means, logits)

    return SaliencySetup(
        model_for=lambda index: _Select(action, index),
        pixels=pixels,
        layers_from=enc.encoder,
        num_prefix_tokens=int(getattr(enc.encoder.backbone, "num_prefix_tokens", 0)),
        to_frame=_resize_to(frame.shape[:2]),
        describe="BC-GMM low-noise mode action (mean of the most probable component), normalised units",
    )


def diffusion_setup(
    policy: Any, obs: dict[str, np.ndarray], ddim_steps: int = 10, seed: int = 0
) -> SaliencySetup:
    from r900ssl.policies.diffusion import build_schedulers

    encoder, unet = policy.inference_modules()
    device = next(unet.parameters()).device
    images = torch.as_tensor(np.ascontiguousarray(obs["top_rgb"]), device=device)
    proprio = torch.as_tensor(np.asarray(obs["proprio"], np.float32), device=device)
    if images.shape[0] != policy.n_obs_steps:
        raise ConfigError(f"diffusion saliency needs {policy.n_obs_steps} frames, got {images.shape[0]}")
    encoder.eval()
    pixels_all = encoder.normalize_pixels(images)  # centre crops (eval mode)
    nprop = policy.normalizer["proprio"].normalize(proprio)
    with torch.no_grad():
        past = encoder.encode_pixels(pixels_all[:-1])  # earlier frames: held fixed
    _, ddim = build_schedulers(policy.config["num_train_timesteps"], policy.config["beta_schedule"], "ddim")
    noise = torch.randn((1, policy.horizon, ACTION_DIM), generator=torch.Generator().manual_seed(seed)).to(
        device
    )
    t_exec = policy.n_obs_steps - 1

    def action(px: Tensor) -> Tensor:
        b = px.shape[0]
        feats = torch.cat([past[None].expand(b, -1, -1), encoder.encode_pixels(px)[:, None]], dim=1)
        cond = torch.cat([feats, nprop[None].expand(b, -1, -1)], dim=-1).reshape(b, -1)
        ddim.set_timesteps(ddim_steps, device=device)
        x = noise.expand(b, -1, -1)
        for t in ddim.timesteps:
            x = ddim.step(unet(x, t, cond), t, x, eta=0.0).prev_sample
        return x[:, t_exec]

    h, w = images.shape[1:3]
    crop = pixels_all.shape[-1]
    top, left = (h - crop) // 2, (w - crop) // 2

    def to_frame(maps: Tensor) -> Tensor:
        full = maps.new_zeros(maps.shape[0], h, w)
        full[:, top : top + crop, left : left + crop] = maps
        return full

    return SaliencySetup(
        model_for=lambda index: _Select(action, index),
        pixels=pixels_all[-1:].detach(),
        layers_from=encoder,
        num_prefix_tokens=int(getattr(encoder, "num_prefix_tokens", 0)),
        to_frame=to_frame,
        describe=(
            f"Diffusion Policy first executed action of a deterministic {ddim_steps}-step DDIM sample "
            "(EMA nets, fixed noise), normalised units; current frame only"
        ),
    )


SETUPS: dict[str, Callable[..., SaliencySetup]] = {"bc_gmm": bc_gmm_setup, "diffusion": diffusion_setup}


def policy_setup(policy: Any, obs: dict[str, np.ndarray], **kw: Any) -> SaliencySetup:
    """The :class:`SaliencySetup` of a policy (its own ``saliency_setup`` method, or an adapter)."""
    if hasattr(policy, "saliency_setup"):
        return policy.saliency_setup(obs, **kw)
    if policy.name not in SETUPS:
        raise ConfigError(
            f"no saliency target for policy {policy.name!r}; choices: {', '.join(sorted(SETUPS))}"
        )
    if policy.name != "diffusion":
        kw = {}
    return SETUPS[policy.name](policy, obs, **kw)
