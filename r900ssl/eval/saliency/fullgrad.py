"""FullGrad saliency (Srinivas & Fleuret, NeurIPS 2019) for any image encoder + head, and the share of
saliency mass on the task area.

FullGrad decomposes the output ``f(x)`` of a network with biases into an input-gradient term and one
bias-gradient term per layer (the paper's Eq. 2, "full-gradient" completeness)::

    f(x) = <grad_x f, x> + sum_layers sum_c <grad_{z_l} f, b_l>          (exact for ReLU nets)

and the saliency map is (the paper's Eq. 6)::

    S(x) = psi(|grad_x f * x|) + sum_layers sum_c psi(|grad_{z_l} f * b_l|)

where ``z_l`` is the output of layer ``l``, ``b_l`` its bias broadcast over the output, and ``psi``
takes the absolute value, rescales each map to [0, 1] and bilinearly resizes it to the input size.

What ``pytorch-grad-cam``'s ``FullGrad`` misses: it collects only ``Conv2d`` and ``BatchNorm2d`` biases.
On a GroupNorm ResNet (Diffusion Policy's encoder) that drops every normalisation bias, and on a ViT it
keeps only the patch-embedding conv, so the map is almost input x gradient. Here every layer with a
bias is used:

* ``Conv2d``: ``b`` per output channel, map ``sum_c |g_c * b_c|`` on the layer's grid;
* ``BatchNorm2d`` (eval mode): the effective bias ``beta - gamma * mu / sqrt(var + eps)`` (as the
  official implementation and pytorch-grad-cam);
* ``GroupNorm`` (any 4-D input): ``beta``; ``LayerNorm`` and ``Linear`` on ViT tokens ``(B, N, D)``:
  ``b`` per feature, the per-token map ``sum_d |g_{n,d} * b_d|`` laid out on the patch grid (prefix
  tokens such as the class token dropped, they have no position) and upsampled;
* layers whose output has no spatial layout (the pooled head, ``Linear`` on ``(B, D)``) enter the
  completeness sum but cannot be drawn and are left out of the map.

For GroupNorm and LayerNorm the normalisation ``(x - mean(x)) / std(x)`` is not an affine map of the
input, so ``beta`` is the only input-independent offset and completeness is not exact (neither is it
through attention softmaxes or Mish); the map is still the FullGrad map as defined above.
``completeness(...)`` returns the two sides so users can check how far a network is from the identity.

>>> import torch
>>> task_area_share(torch.tensor([[1.0, 3.0]]), torch.tensor([[False, True]]))
0.75
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from r900ssl.errors import ConfigError, DataError

BIAS_LAYER_TYPES = (nn.Conv2d, nn.BatchNorm2d, nn.GroupNorm, nn.LayerNorm, nn.Linear)
POSTPROCESS = ("fullgrad", "gradcam")


# --- the task-area share ------------------------------------------------------------------------
def task_area_share(saliency: Tensor | np.ndarray, mask: Tensor | np.ndarray) -> float:
    """Share of the saliency mass on the task area: ``sum(S * M) / sum(S)``.

    ``saliency`` (H, W) non-negative; ``mask`` (H, W) bool (cubes and gripper from the simulator's
    segmentation). A map spread uniformly scores the mask's area fraction (see :func:`area_fraction`);
    1 means all saliency is on the task. Returns NaN for an all-zero map (nothing to share).
    """
    s = torch.as_tensor(np.asarray(saliency) if not isinstance(saliency, Tensor) else saliency).double()
    m = torch.as_tensor(np.asarray(mask) if not isinstance(mask, Tensor) else mask)
    if s.shape != m.shape or s.dim() != 2:
        raise DataError(
            f"saliency {tuple(s.shape)} and mask {tuple(m.shape)} must be (H, W) maps of the same size"
        )
    if m.dtype != torch.bool:
        raise DataError(f"mask must be boolean (True on the task area), got dtype {m.dtype}")
    if bool((s < 0).any()):
        raise DataError(f"saliency must be non-negative, found minimum {float(s.min()):.3g}")
    total = float(s.sum())
    return float("nan") if total == 0.0 else float(s[m].sum()) / total


def area_fraction(mask: Tensor | np.ndarray) -> float:
    """Fraction of the frame covered by the mask: the task-area share of a uniform saliency map."""
    m = np.asarray(mask, dtype=bool)
    return float(m.mean())


# --- FullGrad -------------------------------------------------------------------------------------
def effective_bias(layer: nn.Module) -> Tensor | None:
    """The input-independent offset a layer adds to its output (``None`` when it has none)."""
    if isinstance(layer, nn.BatchNorm2d):
        if layer.running_mean is None or layer.training:
            return layer.bias.detach() if layer.bias is not None else None
        weight = layer.weight if layer.weight is not None else torch.ones_like(layer.running_mean)
        bias = layer.bias if layer.bias is not None else torch.zeros_like(layer.running_mean)
        return (bias - layer.running_mean * weight / torch.sqrt(layer.running_var + layer.eps)).detach()
    bias = getattr(layer, "bias", None)
    return bias.detach() if isinstance(bias, Tensor) else None


def bias_layers(module: nn.Module, types: tuple[type, ...] = BIAS_LAYER_TYPES) -> list[tuple[str, nn.Module]]:
    """Every sub-module of one of ``types`` that has a bias, in definition order."""
    return [
        (name, m)
        for name, m in module.named_modules()
        if isinstance(m, types) and effective_bias(m) is not None
    ]


@dataclass
class FullGradTerms:
    """Raw (signed, un-normalised) FullGrad terms for a batch.

    input: ``x * grad_x f`` (B, C, H, W). spatial: per layer, ``b * grad_z f`` summed over channels
    on the layer's own grid (B, h, w). nonspatial: per layer, ``sum(b * grad_z f)`` (B,) of layers
    without a spatial layout. output: ``f(x)`` (B,).
    """

    input: Tensor
    spatial: dict[str, Tensor]
    spatial_channels: dict[str, Tensor]
    nonspatial: dict[str, Tensor]
    output: Tensor


class FullGrad:
    """FullGrad maps for ``model(images) -> scalar per sample`` (see the module docstring).

    Args:
        model: maps a float image batch ``(B, 3, H, W)`` to ``(B,)`` (the scalar explained). Use
            :class:`ScalarTarget` to wrap ``encoder + head + selection``.
        layers_from: the module whose bias layers are collected (default ``model``); pass the
            encoder to restrict the map to the vision part.
        num_prefix_tokens: leading ViT tokens without a patch position (class/register tokens).
        layer_types: which layer kinds count (default: Conv2d, BatchNorm2d, GroupNorm, LayerNorm,
            Linear; ``(nn.Conv2d, nn.BatchNorm2d)`` reproduces pytorch-grad-cam).
    """

    def __init__(
        self,
        model: nn.Module,
        layers_from: nn.Module | None = None,
        num_prefix_tokens: int = 0,
        layer_types: tuple[type, ...] = BIAS_LAYER_TYPES,
    ):
        self.model = model
        self.layers = bias_layers(layers_from if layers_from is not None else model, layer_types)
        # No bias layer at all (e.g. a bias-free conv net under Conv/BN-only FullGrad) leaves the
        # input x gradient term alone; that is allowed but is no longer FullGrad proper.
        self.num_prefix_tokens = int(num_prefix_tokens)

    def terms(self, images: Tensor) -> FullGradTerms:
        """One forward and backward pass; returns the signed terms (see :class:`FullGradTerms`)."""
        images = images.detach().clone().requires_grad_(True)
        outputs: dict[str, list[torch.Size]] = {}
        grads: dict[str, list[Tensor]] = {}

        def capture(name: str) -> Callable:
            def hook(_module: nn.Module, _inputs: tuple, out: Tensor) -> None:
                if isinstance(out, Tensor) and out.requires_grad:
                    index = len(outputs.setdefault(name, []))
                    outputs[name].append(out.shape)  # only the layout is needed, not the values
                    grads.setdefault(name, []).append(torch.zeros(()))

                    # A tensor hook (not autograd.grad on the tensor): it receives the gradient of
                    # the value this layer produced even if a later in-place ReLU overwrites it.
                    def store(g: Tensor, name: str = name, index: int = index) -> None:
                        grads[name][index] = g.detach()

                    out.register_hook(store)

            return hook

        handles = [layer.register_forward_hook(capture(name)) for name, layer in self.layers]
        try:
            with torch.enable_grad():
                out = self.model(images)
                if out.dim() != 1 or out.shape[0] != images.shape[0]:
                    raise ConfigError(
                        f"the explained model must return one scalar per image (B,), got {tuple(out.shape)}"
                    )
                out.sum().backward()
        finally:
            for h in handles:
                h.remove()
        spatial, spatial_channels, nonspatial = {}, {}, {}
        for name, layer in self.layers:
            if name not in outputs:
                continue
            bias = effective_bias(layer)
            for i, (shape, g) in enumerate(zip(outputs[name], grads[name])):
                key = name if len(outputs[name]) == 1 else f"{name}#{i}"
                if g.dim() == 0:  # the output did not reach f
                    continue
                kind, term = self._bias_term(g, bias, shape)
                if kind == "spatial":
                    spatial_channels[key] = term
                    spatial[key] = term.sum(1)
                else:
                    nonspatial[key] = term
        input_term = (images.grad * images).detach()
        return FullGradTerms(input_term, spatial, spatial_channels, nonspatial, out.detach())

    def _bias_term(self, grad: Tensor, bias: Tensor, shape: torch.Size) -> tuple[str, Tensor]:
        if grad.dim() == 4 and bias.numel() == shape[1]:  # (B, C, h, w), channel-first
            return "spatial", grad * bias.view(1, -1, 1, 1)
        if grad.dim() == 3 and bias.numel() == shape[-1]:  # ViT tokens (B, N, D), feature-last
            per_token = grad * bias.view(1, 1, -1)  # (B, N, D)
            patches = per_token[:, self.num_prefix_tokens :]
            side = round(patches.shape[1] ** 0.5)
            if side * side == patches.shape[1]:
                # Channels = features: (B, D, side, side), as a conv layer's map.
                return "spatial", patches.transpose(1, 2).reshape(grad.shape[0], -1, side, side)
            return "nonspatial", per_token.flatten(1).sum(1)
        return "nonspatial", (
            grad * bias.reshape((1,) * (grad.dim() - bias.dim()) + tuple(bias.shape))
        ).flatten(1).sum(1)

    def completeness(self, images: Tensor) -> dict[str, Tensor]:
        """The two sides of FullGrad's completeness: ``output`` and ``input + bias`` terms, each (B,)."""
        t = self.terms(images)
        bias = sum((v.flatten(1).sum(1) for v in t.spatial.values()), torch.zeros_like(t.output))
        bias = bias + sum(t.nonspatial.values(), torch.zeros_like(t.output))
        return {"output": t.output, "input": t.input.flatten(1).sum(1), "bias": bias}

    def __call__(self, images: Tensor, postprocess: str = "fullgrad") -> Tensor:
        """Saliency maps ``(B, H, W)`` in [0, 1] for float images ``(B, 3, H, W)``.

        ``postprocess``: ``fullgrad`` (the official implementation, idiap/fullgrad-saliency's
        ``FullGrad.saliency``: each term's |.| is rescaled to [0, 1] over all its channels together
        (subtract the min, divide by max + 1e-6), resized bilinearly with ``align_corners=True``, then
        summed over channels and layers) or ``gradcam`` (pytorch-grad-cam: every channel rescaled on its
        own, the 3 input channels too, eps 1e-7, resized like ``cv2.resize``: ``align_corners=False``).
        """
        if postprocess not in POSTPROCESS:
            raise ConfigError(f"unknown postprocess {postprocess!r}; choices: {', '.join(POSTPROCESS)}")
        t = self.terms(images)
        size = tuple(images.shape[-2:])
        official = postprocess == "fullgrad"
        kw = {"per_channel": not official, "align_corners": official, "eps": 1e-6 if official else 1e-7}
        total = _psi(t.input.abs(), size, **kw).sum(1)
        for term in t.spatial_channels.values():
            total = total + _psi(term.abs(), size, **kw).sum(1)
        return _rescale(total)


def _rescale(maps: Tensor, dims: tuple[int, ...] | None = None, eps: float = 1e-7) -> Tensor:
    """Min-max to [0, 1] per sample (over ``dims``, default all but the batch dim)."""
    dims = dims or tuple(range(1, maps.dim()))
    lo = maps.amin(dim=dims, keepdim=True)
    maps = maps - lo
    return maps / (maps.amax(dim=dims, keepdim=True) + eps)


def _psi(term: Tensor, size: tuple[int, int], per_channel: bool, align_corners: bool, eps: float) -> Tensor:
    """``|term|`` (B, C, h, w) rescaled to [0, 1] (per channel or per sample), then bilinear to ``size``."""
    term = _rescale(term, (2, 3) if per_channel else None, eps=eps)
    if tuple(term.shape[-2:]) != size:
        term = F.interpolate(term, size=size, mode="bilinear", align_corners=align_corners)
    return term


# --- the scalar explained -------------------------------------------------------------------------
class ScalarTarget(nn.Module):
    """``images -> (B,)``: ``select(head(encoder(images)))``, the scalar FullGrad explains.

    ``head`` maps the encoder's output to a vector (e.g. a policy's normalised action); ``index``
    picks one component (``None``: the vector's L2 norm, e.g. of a bare encoder's features).
    """

    def __init__(self, encoder: nn.Module, head: nn.Module | None = None, index: int | None = None):
        super().__init__()
        self.encoder = encoder
        self.head = head if head is not None else nn.Identity()
        self.index = index

    def forward(self, images: Tensor) -> Tensor:
        out = self.head(self.encoder(images))
        if out.dim() != 2:
            raise ConfigError(f"the head must return (B, K), got {tuple(out.shape)}")
        if self.index is None:
            return out.norm(dim=1)
        if not -out.shape[1] <= self.index < out.shape[1]:
            raise ConfigError(f"component index {self.index} out of range for a {out.shape[1]}-vector")
        return out[:, self.index]


def combined_map(fullgrad: FullGrad, targets: Iterable[ScalarTarget], images: Tensor, **kw) -> Tensor:
    """Mean of the (normalised) maps of several scalars, e.g. all five action components."""
    maps = []
    for target in targets:
        fullgrad.model = target
        maps.append(fullgrad(images, **kw))
    return _rescale(torch.stack(maps).mean(0))
