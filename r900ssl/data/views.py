"""View transforms of the SSL objectives, split into a CPU part and a batch part.

The reference recipes (MoCo v3, DINO, MAE) run every augmentation per image in PIL inside the data
loader, where a 23-px Gaussian blur dominates the cost. Here each recipe is two
pieces:

* the **CPU part** (:class:`MultiView`), run per frame in the loader workers: random-resized crop,
  horizontal flip and resize with OpenCV, returning uint8 ``(3, S, S)`` tensors, one per view;
* the **batch part** (:class:`BatchAugment`), an ``nn.Module`` applied to the whole batch on any
  device (CPU or GPU) with per-sample random parameters: colour jitter (brightness, contrast,
  saturation, hue in a random order per sample, as torchvision's ``ColorJitter``), grayscale,
  Gaussian blur, solarize, then normalisation with the ImageNet mean/std.

Flip commutes with every batch-part operation (all are per-pixel or isotropic), so moving it before
them leaves the distribution of views unchanged.

Recipes (``build_views(name)``):

* ``moco_v3``: MoCo v3 (Chen et al. 2021, ``moco-v3/main_moco.py``): two 224-px views, crop scale
  (0.08, 1), jitter 0.4/0.4/0.2/0.1 with p=0.8, grayscale p=0.2, blur sigma (0.1, 2) with p=1.0 /
  0.1, solarize p=0 / 0.2, flip.
* ``dino``: DINO (Caron et al. 2021, ``dino/main_dino.py`` ViT defaults): two global 224-px crops
  scale (0.4, 1) (blur 1.0 / 0.1, solarize 0 / 0.2) and ``n_local`` 96-px crops scale (0.05, 0.4)
  with blur p=0.5; jitter and grayscale as MoCo v3.
* ``mae``: MAE (He et al. 2022): one view, crop scale (0.2, 1), flip, normalisation only.

>>> cpu, batch = build_views("moco_v3", seed=0)
>>> import numpy as np, torch
>>> v1, v2 = cpu(np.zeros((256, 341, 3), np.uint8))
>>> tuple(v1.shape), v1.dtype
((3, 224, 224), torch.uint8)
>>> out = batch([v1[None], v2[None]])
>>> tuple(out[0].shape), out[0].dtype
((1, 3, 224, 224), torch.float32)
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import cv2
import numpy as np
import torch
from torch import nn

from r900ssl.errors import ConfigError, DataError, unknown_choice
from r900ssl.registry import Registry

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
VIEWS = Registry("view recipe")
log = logging.getLogger(__name__)


# ----------------------------------------------------------------------------------------------
# CPU part


def random_resized_crop_params(
    rng: np.random.Generator, height: int, width: int, scale: tuple[float, float], ratio: tuple[float, float]
) -> tuple[int, int, int, int]:
    """``(top, left, h, w)`` of a random crop, transcribed from torchvision's
    ``RandomResizedCrop.get_params``: 10 tries of area fraction ~ U(scale) and log-uniform aspect
    ratio, then a central crop as fallback.

    The draws are those of ``rng.uniform(lo, hi)`` and ``rng.integers(0, n)``, written as
    ``lo + (hi - lo) * rng.random()`` (numpy's uniform computes exactly this) and ``rng.integers(n)``:
    the same numbers at under half the cost of the calls (about 18 -> 8 us per crop)."""
    area = height * width
    log_lo = math.log(ratio[0])
    log_span = math.log(ratio[1]) - log_lo
    scale_lo = scale[0]
    scale_span = scale[1] - scale_lo
    uniform01 = rng.random
    for _ in range(10):
        target_area = area * (scale_lo + scale_span * uniform01())
        aspect = math.exp(log_lo + log_span * uniform01())
        w = round(math.sqrt(target_area * aspect))
        h = round(math.sqrt(target_area / aspect))
        if 0 < w <= width and 0 < h <= height:
            top = int(rng.integers(height - h + 1))
            left = int(rng.integers(width - w + 1))
            return top, left, h, w
    in_ratio = width / height
    if in_ratio < min(ratio):
        w, h = width, round(width / min(ratio))
    elif in_ratio > max(ratio):
        h, w = height, round(height * max(ratio))
    else:
        w, h = width, height
    return (height - h) // 2, (width - w) // 2, h, w


@dataclass(frozen=True)
class CropView:
    """One view's geometric part: random-resized crop to ``size`` px, then horizontal flip."""

    size: int = 224
    scale: tuple[float, float] = (0.08, 1.0)
    ratio: tuple[float, float] = (3 / 4, 4 / 3)
    flip_p: float = 0.5

    def __call__(
        self, img: np.ndarray, rng: np.random.Generator, out: np.ndarray | None = None
    ) -> np.ndarray:
        """The ``(size, size, 3)`` view of ``img``; with ``out`` (a C-contiguous uint8 array of that
        shape) it is written there, with no other allocation."""
        top, left, h, w = random_resized_crop_params(rng, img.shape[0], img.shape[1], self.scale, self.ratio)
        crop = img[top : top + h, left : left + w]  # a view: OpenCV reads the strided region
        size = self.size
        if min(h, w) >= 2 * size:
            # Beyond a 2x shrink the box filter (INTER_AREA, antialiased like PIL's resize), where
            # bilinear would alias; then the flip, in place (OpenCV swaps the columns pairwise).
            out = cv2.resize(crop, (size, size), dst=out, interpolation=cv2.INTER_AREA)
            if rng.random() < self.flip_p:
                out = cv2.flip(out, 1, dst=out)
            return out
        # Up to a 2x shrink (from 256-px frames to 224 px it is at most 1.5x) bilinear, as one
        # cv2.warpAffine that also flips: output pixel x samples the crop at (x + 0.5) * w / size - 0.5
        # (cv2.resize's pixel-centre mapping), or at (size - 0.5 - x) * w / size - 0.5 when flipped, with
        # the crop's edge pixels repeated outside it as cv2.resize does. Within 1 grey level of
        # cv2.resize + cv2.flip (warpAffine rounds the sample positions to 1/32 px) at about 2/3 of
        # the cost.
        sx, sy = w / size, h / size
        if rng.random() < self.flip_p:
            m = np.array([[-sx, 0.0, (size - 0.5) * sx - 0.5], [0.0, sy, 0.5 * sy - 0.5]])
        else:
            m = np.array([[sx, 0.0, 0.5 * sx - 0.5], [0.0, sy, 0.5 * sy - 0.5]])
        return cv2.warpAffine(
            crop,
            m,
            (size, size),
            dst=out,
            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_REPLICATE,
        )


class MultiView:
    """The CPU part: ``(H, W, 3)`` uint8 RGB frame -> tuple of uint8 ``(3, S, S)`` tensors, one per view
    (a single tensor when there is one view). ``seed(s)`` resets the random stream; the loader calls
    it in each worker with a seed derived from (seed, rank, worker, epoch)."""

    def __init__(
        self,
        views: Sequence[CropView],
        seed: int | None = None,
        photometric: Sequence[ColorAugment] | None = None,
    ):
        if not views:
            raise ConfigError("a view transform needs at least one view")
        self.views = tuple(views)
        # With ``photometric`` (one entry per view; the last repeats) the colour augmentations run
        # here, per image in uint8 with OpenCV, instead of in BatchAugment: the fast all-CPU path.
        self.photometric = tuple(photometric) if photometric else None
        self.rng = np.random.default_rng(seed)
        self._scratch: list[np.ndarray] | None = None  # per-view HWC buffers of write_views

    def seed(self, seed: int | Sequence[int]) -> None:
        self.rng = np.random.default_rng(seed)

    def __call__(self, img: np.ndarray) -> torch.Tensor | tuple[torch.Tensor, ...]:
        self._check(img)
        # (3, S, S) views of the HWC arrays, without a copy: the loader's torch.stack makes the one copy.
        out = tuple(torch.from_numpy(c).permute(2, 0, 1) for c in self._crops(img))
        return out[0] if len(out) == 1 else out

    def _check(self, img: np.ndarray) -> None:
        if not isinstance(img, np.ndarray) or img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
            shape = getattr(img, "shape", None)
            raise DataError(
                f"view transform got an image of shape {shape}, dtype {getattr(img, 'dtype', None)}; "
                "expected (H, W, 3) uint8 RGB"
            )

    def _crops(self, img: np.ndarray, scratch: Sequence[np.ndarray] | None = None) -> list[np.ndarray]:
        """The HWC views of ``img`` (into ``scratch[i]`` when given), in the random-draw order that
        every entry point shares: each view's crop and flip, then each view's photometric part."""
        crops = [v(img, self.rng, None if scratch is None else scratch[i]) for i, v in enumerate(self.views)]
        if self.photometric is not None:
            last = len(self.photometric) - 1
            crops = [
                photometric_uint8(c, self.photometric[min(i, last)], self.rng) for i, c in enumerate(crops)
            ]
        return crops

    @property
    def sizes(self) -> tuple[int, ...]:
        """The side length of each view."""
        return tuple(v.size for v in self.views)

    def write_views(self, img: np.ndarray, outs: Sequence[np.ndarray]) -> None:
        """Write the views of ``img`` into ``outs[i]``, uint8 ``(3, S_i, S_i)`` planes (e.g. one
        sample's slots of a preallocated batch): the same values and random draws as ``__call__``.

        Each view is resized (and flipped in place) into a reused HWC buffer, then ``cv2.split``
        writes its three channels straight into the planes: the loader's batch needs no
        ``torch.stack`` and no strided HWC -> CHW copy."""
        self._check(img)
        scratch = self._scratch
        if scratch is None or [b.shape[0] for b in scratch] != list(self.sizes):
            scratch = self._scratch = [np.empty((s, s, 3), np.uint8) for s in self.sizes]
        for crop, planes in zip(self._crops(img, scratch), outs):
            cv2.split(crop, [planes[0], planes[1], planes[2]])

    def __repr__(self) -> str:
        return f"MultiView({list(self.views)})"


# ----------------------------------------------------------------------------------------------
# batch part


@dataclass(frozen=True)
class ColorAugment:
    """One view's photometric part (probabilities per sample)."""

    jitter_p: float = 0.8
    brightness: float = 0.4
    contrast: float = 0.4
    saturation: float = 0.2
    hue: float = 0.1
    grayscale_p: float = 0.2
    blur_p: float = 1.0
    blur_sigma: tuple[float, float] = (0.1, 2.0)
    solarize_p: float = 0.0


def _solarize_lut() -> np.ndarray:
    lut = np.arange(256, dtype=np.uint8)
    return np.where(lut >= 128, 255 - lut, lut).astype(np.uint8)


_SOLARIZE = _solarize_lut()


_JITTER_OPS = ("brightness", "contrast", "saturation", "hue")


def adjust_uint8(img: np.ndarray, op: str, f: float) -> np.ndarray:
    """One colour-jitter operation on a uint8 RGB image, as torchvision's PIL functions
    (``adjust_brightness`` / ``_contrast`` / ``_saturation`` / ``_hue``) compute it."""
    if op == "brightness":  # blend with black
        return cv2.addWeighted(img, f, img, 0.0, 0.0)
    if op == "contrast":  # blend with the mean grey level
        mean = float(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY).mean())
        return cv2.addWeighted(img, f, img, 0.0, (1.0 - f) * mean)
    if op == "saturation":  # blend with the grey image
        gray = cv2.cvtColor(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY), cv2.COLOR_GRAY2RGB)
        return cv2.addWeighted(img, f, gray, 1.0 - f, 0.0)
    if op == "hue":  # rotate H in HSV (full 0..255 range, wrapping as uint8)
        if f == 0.0:
            return img
        hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV_FULL)
        hsv[..., 0] += np.uint8(round(f * 255) % 256)
        return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB_FULL)
    raise unknown_choice("colour jitter operation", op, _JITTER_OPS)


def photometric_uint8(img: np.ndarray, aug: ColorAugment, rng: np.random.Generator) -> np.ndarray:
    """The photometric part on one (H, W, 3) uint8 RGB image with OpenCV, in uint8 as PIL does
    (the reference recipes run in PIL): colour jitter in a random order, grayscale, Gaussian blur,
    solarize. Same probabilities and ranges as :class:`BatchAugment`."""
    out = img
    if rng.random() < aug.jitter_p:
        factors = (
            rng.uniform(max(0.0, 1 - aug.brightness), 1 + aug.brightness),
            rng.uniform(max(0.0, 1 - aug.contrast), 1 + aug.contrast),
            rng.uniform(max(0.0, 1 - aug.saturation), 1 + aug.saturation),
            rng.uniform(-aug.hue, aug.hue),
        )
        for op in rng.permutation(4):
            out = adjust_uint8(out, _JITTER_OPS[op], factors[op])
    if rng.random() < aug.grayscale_p:
        out = cv2.cvtColor(cv2.cvtColor(out, cv2.COLOR_RGB2GRAY), cv2.COLOR_GRAY2RGB)
    if rng.random() < aug.blur_p:
        sigma = rng.uniform(*aug.blur_sigma)
        k = 2 * math.ceil(3 * sigma) + 1
        out = cv2.GaussianBlur(out, (k, k), sigmaX=sigma, sigmaY=sigma, borderType=cv2.BORDER_REFLECT_101)
    if rng.random() < aug.solarize_p:
        out = cv2.LUT(out, _SOLARIZE)
    return out


def _gray(x: torch.Tensor) -> torch.Tensor:
    """ITU-R 601-2 luma, as torchvision's rgb_to_grayscale: (B, 3, H, W) -> (B, 1, H, W)."""
    r, g, b = x.unbind(1)
    return (0.299 * r + 0.587 * g + 0.114 * b).unsqueeze(1)


def adjust_hue(x: torch.Tensor, shift: torch.Tensor) -> torch.Tensor:
    """Rotate the hue of (B, 3, H, W) images in [0, 1] by ``shift`` (B,) turns, in HSV as torchvision's
    ``adjust_hue`` (RGB -> HSV, h += shift mod 1, HSV -> RGB)."""
    maxc, _ = x.max(1)
    minc, _ = x.min(1)
    eqc = maxc == minc
    cr = maxc - minc
    ones = torch.ones_like(maxc)
    s = cr / torch.where(eqc, ones, maxc)
    cr_div = torch.where(eqc, ones, cr)
    r, g, b = x.unbind(1)
    rc, gc, bc = (maxc - r) / cr_div, (maxc - g) / cr_div, (maxc - b) / cr_div
    hr = (maxc == r) * (bc - gc)
    hg = ((maxc == g) & (maxc != r)) * (2.0 + rc - bc)
    hb = ((maxc != g) & (maxc != r)) * (4.0 + gc - rc)
    h = torch.fmod((hr + hg + hb) / 6.0 + 1.0, 1.0)
    h = torch.remainder(h + shift.view(-1, 1, 1), 1.0)
    # HSV -> RGB in closed form: c_n = v - v s clamp(min(k, 4 - k), 0, 1), k = (n + 6h) mod 6.
    v = maxc
    out = []
    for n in (5.0, 3.0, 1.0):
        k = torch.remainder(n + h * 6.0, 6.0)
        out.append(v - v * s * torch.clamp(torch.minimum(k, 4.0 - k), 0.0, 1.0))
    return torch.stack(out, 1).clamp_(0, 1)


def gaussian_blur(x: torch.Tensor, sigma: torch.Tensor, radius: int | None = None) -> torch.Tensor:
    """Separable Gaussian blur of (B, C, H, W) with one ``sigma`` (B,) per image (reflect padding).

    The kernel spans +-``radius`` px (default 3 sigma_max: 99.7 % of the mass) instead of
    torchvision's fixed 23 px, which gives the same images at half the cost for sigma <= 2."""
    bsz, ch, hgt, wid = x.shape
    if radius is None:
        radius = max(1, math.ceil(3.0 * float(sigma.max())))
    t = torch.arange(-radius, radius + 1, device=x.device, dtype=x.dtype)
    k = torch.exp(-0.5 * (t.view(1, -1) / sigma.view(-1, 1).to(x.dtype)) ** 2)
    k = (k / k.sum(1, keepdim=True)).repeat_interleave(ch, 0)  # (B*C, 2r+1)
    y = x.reshape(1, bsz * ch, hgt, wid)
    y = torch.nn.functional.pad(y, (radius, radius, radius, radius), mode="reflect")
    y = torch.nn.functional.conv2d(y, k.view(bsz * ch, 1, 1, -1), groups=bsz * ch)
    y = torch.nn.functional.conv2d(y, k.view(bsz * ch, 1, -1, 1), groups=bsz * ch)
    return y.view(bsz, ch, hgt, wid)


def augment_kernel(
    x: torch.Tensor,
    table: torch.Tensor,
    mean: torch.Tensor,
    std: torch.Tensor,
    *,
    scale: float,
    jitter: bool,
    gray: bool,
    blur: bool,
    solarize: bool,
    radius: int,
    channels_last: bool = False,
) -> torch.Tensor:
    """The photometric augmentation of a ``(B, 3, H, W)`` view with per-sample parameters ``table``
    (:meth:`BatchAugment.pack`), then normalisation: a fixed sequence of tensor operations.

    Every sample goes through every operation; a sample that does not take one gets it with identity
    factors or keeps its input through ``torch.where``. So nothing depends on the drawn values (no
    boolean-mask gathers, no ``nonzero``, no host synchronisation) and ``torch.compile`` sees one graph.
    ``jitter`` / ``gray`` / ``blur`` / ``solarize`` say whether the recipe has the operation at all.
    Runs in float32: bf16's 8 significant bits are coarser than the 256 input levels above 0.5.
    """

    def col(j: int) -> torch.Tensor:
        return table[:, j].view(-1, 1, 1, 1)

    x = x.float() * scale if scale != 1.0 else x.float()
    if jitter:
        hue = table[:, BatchAugment._HUE]
        for step in range(4):
            g = _gray(x)
            blended = col(3 * step) * x + col(3 * step + 1) * g
            blended = (blended + col(3 * step + 2) * g.mean(dim=(1, 2, 3), keepdim=True)).clamp(0, 1)
            x = torch.where(col(BatchAugment._HUE_AT + step) > 0, adjust_hue(blended, hue), blended)
    if gray:
        x = torch.where(col(BatchAugment._GRAY) > 0, _gray(x).expand_as(x), x)
    if blur:
        x = torch.where(
            col(BatchAugment._BLUR) > 0, gaussian_blur(x, table[:, BatchAugment._SIGMA], radius), x
        )
    if solarize:
        # PIL's solarize inverts pixels >= 128 (of 255).
        x = torch.where((col(BatchAugment._SOLAR) > 0) & (x >= 128 / 255), 1.0 - x, x)
    x = (x - mean) / std
    return x.contiguous(memory_format=torch.channels_last) if channels_last else x


class BatchAugment(nn.Module):
    """The batch part: a list of uint8 (or float in [0, 1]) ``(B, 3, S, S)`` views -> list of float
    views, photometrically augmented with per-sample random parameters and normalised.

    ``augments[i]`` applies to view i; views beyond the list use the last entry (DINO's local crops).
    Random parameters come from a CPU ``torch.Generator`` (``seed``), so a seed gives the same views
    on any device. Accepts and returns a batch dict too (``batch["views"]`` replaced).
    """

    def __init__(
        self,
        augments: Sequence[ColorAugment],
        mean: Sequence[float] = IMAGENET_MEAN,
        std: Sequence[float] = IMAGENET_STD,
        seed: int | None = None,
    ):
        super().__init__()
        if not augments:
            raise ConfigError("BatchAugment needs at least one view augmentation")
        self.augments = tuple(augments)
        self.register_buffer(
            "mean", torch.tensor(mean, dtype=torch.float32).view(1, 3, 1, 1), persistent=False
        )
        self.register_buffer("std", torch.tensor(std, dtype=torch.float32).view(1, 3, 1, 1), persistent=False)
        self.generator = torch.Generator()
        self.generator.manual_seed(seed if seed is not None else int(torch.randint(0, 2**62, (1,)).item()))
        self._kernel = augment_kernel

    def seed(self, seed: int) -> None:
        self.generator.manual_seed(seed)

    def _uniform(self, n: int, lo: float, hi: float) -> torch.Tensor:
        return lo + (hi - lo) * torch.rand(n, generator=self.generator)

    def _coin(self, n: int, p: float) -> torch.Tensor:
        return torch.rand(n, generator=self.generator) < p

    # On the CPU the batch is processed in chunks: the many full-size temporaries of a whole batch
    # do not stay in cache and each costs fresh pages; chunks of a few images do.
    cpu_chunk = 8

    def draw(self, n: int, aug: ColorAugment) -> dict[str, torch.Tensor]:
        """The per-sample random parameters of ``n`` images, drawn on the CPU generator in a fixed
        order (so the same seed gives the same views on every device)."""
        jit = self._coin(n, aug.jitter_p)
        b, c, s = aug.brightness, aug.contrast, aug.saturation
        return {
            "jitter": jit,
            "brightness": torch.where(jit, self._uniform(n, max(0, 1 - b), 1 + b), 1.0),
            "contrast": torch.where(jit, self._uniform(n, max(0, 1 - c), 1 + c), 1.0),
            "saturation": torch.where(jit, self._uniform(n, max(0, 1 - s), 1 + s), 1.0),
            "hue": torch.where(jit, self._uniform(n, -aug.hue, aug.hue), 0.0),
            "order": torch.argsort(torch.rand(n, 4, generator=self.generator), dim=1),  # per-sample order
            "gray": self._coin(n, aug.grayscale_p),
            "blur": self._coin(n, aug.blur_p),
            "sigma": self._uniform(n, *aug.blur_sigma),
            "solarize": self._coin(n, aug.solarize_p),
        }

    # Columns of the packed per-sample parameter table (``pack``): for each of the four jitter steps the
    # blend coefficients (a, c, d), then one hue flag per step, the hue shift, the grayscale, blur and
    # solarize flags and the blur sigma.
    _HUE_AT, _HUE, _GRAY, _BLUR, _SIGMA, _SOLAR = 12, 16, 17, 18, 19, 20
    _COLUMNS = 21

    @staticmethod
    def pack(p: dict[str, torch.Tensor]) -> torch.Tensor:
        """The drawn parameters (``draw``) as one float32 ``(n, 21)`` CPU table, which one copy moves to
        the device.

        The jitter becomes per-sample factors. At each of the four steps the three linear operations
        are one blend ``clamp(a x + c gray(x) + d mean(gray(x)), 0, 1)``: ``(a, c, d)`` is ``(f, 0, 0)``
        for brightness, ``(f, 0, 1 - f)`` for contrast, ``(f, 1 - f, 0)`` for saturation, and
        ``(1, 0, 0)``, exactly the identity, where the step is the sample's hue rotation or the sample
        has no jitter; the hue flag of a step marks the samples whose hue rotation runs there."""
        # (n, 4): the operation of each sample at each step; -1 (identity) for samples without jitter
        op = torch.where(p["jitter"].view(-1, 1), p["order"], -1)
        bri, con, sat = op == 0, op == 1, op == 2
        b, c, s = (p[k].view(-1, 1) for k in ("brightness", "contrast", "saturation"))
        linear = (
            torch.where(bri, b, torch.where(con, c, torch.where(sat, s, 1.0))),
            torch.where(sat, 1 - s, 0.0),
            torch.where(con, 1 - c, 0.0),
        )
        flags = torch.stack([p["gray"], p["blur"]], 1).float()
        return torch.cat(
            [
                torch.stack(linear, 2).flatten(1),  # columns 3 s .. 3 s + 2: (a, c, d) of step s
                (op == 3).float(),
                p["hue"].view(-1, 1),
                flags,
                p["sigma"].view(-1, 1),
                p["solarize"].float().view(-1, 1),
            ],
            1,
        )

    def compile(self, **kwargs) -> None:  # type: ignore[override]
        """Run the tensor part of every call (``augment_kernel``) under ``torch.compile(**kwargs)``; the
        random draws stay eager on the CPU generator, so a seed gives the same views compiled or not."""
        self._kernel = torch.compile(augment_kernel, **kwargs)

    def augment_view(self, x: torch.Tensor, aug: ColorAugment) -> torch.Tensor:
        if x.ndim != 4 or x.shape[1] != 3:
            raise DataError(f"batch view has shape {tuple(x.shape)}, expected (B, 3, H, W)")
        scale = 1.0 / 255.0 if x.dtype == torch.uint8 else 1.0
        if aug.jitter_p == aug.grayscale_p == aug.blur_p == aug.solarize_p == 0.0:
            # Normalisation only (MAE, or photometric="cpu"): one fused pass after the float copy.
            # torch.mul promotes uint8 to float in the same pass and never writes to ``x``.
            out = torch.mul(x, scale / self.std).sub_(self.mean / self.std)
            return out.contiguous(memory_format=torch.channels_last) if x.is_cuda else out
        table = self.pack(self.draw(x.shape[0], aug))
        if x.device.type != "cpu":
            # One asynchronous copy of every parameter of the view (from pinned memory on CUDA).
            table = table.pin_memory() if x.is_cuda else table
            return self._augment(x, table.to(x.device, non_blocking=True), scale, aug)
        if x.shape[0] <= self.cpu_chunk:
            return self._augment(x, table, scale, aug)
        out = torch.empty(x.shape, dtype=torch.float32)
        for lo in range(0, x.shape[0], self.cpu_chunk):
            hi = lo + self.cpu_chunk
            out[lo:hi] = self._augment(x[lo:hi], table[lo:hi], scale, aug)
        return out

    def _augment(self, x: torch.Tensor, table: torch.Tensor, scale: float, aug: ColorAugment) -> torch.Tensor:
        """``x`` augmented with the packed parameters ``table`` (on ``x``'s device)."""
        return self._kernel(
            x,
            table,
            self.mean,
            self.std,
            scale=scale,
            jitter=aug.jitter_p > 0,
            gray=aug.grayscale_p > 0,
            blur=aug.blur_p > 0,
            solarize=aug.solarize_p > 0,
            # One kernel size for the recipe (3 x its largest sigma), whatever sigmas a batch drew:
            # the result of an image must not depend on the other images in its batch or chunk.
            radius=max(1, math.ceil(3.0 * aug.blur_sigma[1])),
            channels_last=x.is_cuda,
        )

    def forward(self, views):
        if isinstance(views, dict):
            return {**views, "views": self.forward(views["views"])}
        if isinstance(views, torch.Tensor):
            return self.augment_view(views, self.augments[0])
        return [
            self.augment_view(v, self.augments[min(i, len(self.augments) - 1)]) for i, v in enumerate(views)
        ]

    def extra_repr(self) -> str:
        return "\n".join(repr(a) for a in self.augments)


# ----------------------------------------------------------------------------------------------
# recipes


PHOTOMETRIC = ("auto", "batch", "cpu")
_NORMALISE_ONLY = ColorAugment(jitter_p=0.0, grayscale_p=0.0, blur_p=0.0, solarize_p=0.0)


def _split(
    crops: list[CropView], augments: list[ColorAugment], seed: int | None, photometric: str
) -> tuple[MultiView, BatchAugment]:
    """Place the photometric augmentations in the batch part (``batch``: any device, GPU) or in
    the CPU part (``cpu``: per image in uint8 with OpenCV; the batch part then only normalises)."""
    if photometric not in ("batch", "cpu"):
        raise unknown_choice("photometric placement", photometric, ("batch", "cpu"))
    batch_seed = None if seed is None else seed + 1
    if photometric == "cpu":
        return MultiView(crops, seed=seed, photometric=augments), BatchAugment(
            [_NORMALISE_ONLY], seed=batch_seed
        )
    return MultiView(crops, seed=seed), BatchAugment(augments, seed=batch_seed)


@VIEWS.register("moco_v3")
def moco_v3_views(
    image_size: int = 224,
    seed: int | None = None,
    scale: tuple[float, float] = (0.08, 1.0),
    photometric: str = "batch",
    flip_p: float = 0.5,
):
    """MoCo v3's asymmetric two-view recipe (``moco-v3/main_moco.py``, augmentation1/2).

    ``scale=(1, 1)`` and ``flip_p=0`` leave only the photometric differences between the two views, so
    the pooled vector is not taught to forget where things are (the recipe's crops and flips teach
    invariance to translation and to the sign of x)."""
    crop = CropView(image_size, tuple(scale), flip_p=_probability("flip_p", flip_p))
    view1 = ColorAugment(blur_p=1.0, solarize_p=0.0)
    view2 = replace(view1, blur_p=0.1, solarize_p=0.2)
    return _split([crop, crop], [view1, view2], seed, photometric)


@VIEWS.register("dino")
def dino_views(
    image_size: int = 224,
    seed: int | None = None,
    n_local: int = 8,
    local_size: int = 96,
    global_scale: tuple[float, float] = (0.4, 1.0),
    local_scale: tuple[float, float] = (0.05, 0.4),
    photometric: str = "batch",
    flip_p: float = 0.5,
):
    """DINO's multi-crop (``dino/main_dino.py`` DataAugmentationDINO, ViT defaults); ``flip_p`` is
    every crop's horizontal-flip probability."""
    if isinstance(n_local, bool) or not isinstance(n_local, int) or n_local < 0:
        raise ConfigError(f"n_local={n_local!r}, expected a non-negative integer")
    flip_p = _probability("flip_p", flip_p)
    glob = CropView(image_size, tuple(global_scale), flip_p=flip_p)
    local = CropView(local_size, tuple(local_scale), flip_p=flip_p)
    g1 = ColorAugment(blur_p=1.0, solarize_p=0.0)
    g2 = replace(g1, blur_p=0.1, solarize_p=0.2)
    loc = replace(g1, blur_p=0.5, solarize_p=0.0)
    augments = [g1, g2] + ([loc] if n_local else [])
    return _split([glob, glob] + [local] * n_local, augments, seed, photometric)


@VIEWS.register("mae")
def mae_views(
    image_size: int = 224,
    seed: int | None = None,
    scale: tuple[float, float] = (0.2, 1.0),
    photometric: str = "batch",
    flip_p: float = 0.5,
):
    """MAE's single view: random-resized crop (0.2, 1), flip, normalise (``mae/main_pretrain.py``).
    There are no photometric augmentations to place, so ``photometric`` changes nothing."""
    crop = CropView(image_size, tuple(scale), flip_p=_probability("flip_p", flip_p))
    return MultiView([crop], seed=seed), BatchAugment(
        [_NORMALISE_ONLY], seed=None if seed is None else seed + 1
    )


def _probability(name: str, p: float) -> float:
    if isinstance(p, bool) or not isinstance(p, (int, float)) or not 0.0 <= p <= 1.0:
        raise ConfigError(f"{name}={p!r}, expected a probability in [0, 1]")
    return float(p)


def resolve_photometric(photometric: str, device: str = "auto") -> str:
    """``batch`` or ``cpu`` for the ``photometric`` option; ``auto`` is ``cpu`` when training runs on
    the CPU (``device``: ``auto`` | ``cpu`` | ``cuda``, ``auto`` meaning CUDA when available, as the
    trainer decides), where the OpenCV uint8 path is about 3x faster, and ``batch`` otherwise."""
    if photometric not in PHOTOMETRIC:
        raise unknown_choice("photometric placement", photometric, PHOTOMETRIC)
    if photometric != "auto":
        return photometric
    if device not in ("auto", "cpu", "cuda"):
        raise unknown_choice("training device", device, ("auto", "cpu", "cuda"))
    on_gpu = device == "cuda" or (device == "auto" and torch.cuda.is_available())
    return "batch" if on_gpu else "cpu"


def build_views(
    name: str, image_size: int = 224, photometric: str = "batch", device: str = "auto", **kw
) -> tuple[MultiView, BatchAugment]:
    """``(cpu_transform, batch_augment)`` of the recipe ``name`` (``moco_v3``, ``dino``, ``mae``).

    ``cpu_transform(frame_uint8_HWC_RGB)`` -> uint8 view tensor(s), for the frame loader;
    ``batch_augment(list_of_BCHW_views)`` -> float normalised views, on the training device.
    ``photometric``: where colour jitter, grayscale, blur and solarize run: ``batch`` (the batch part,
    on the training device), ``cpu`` (the CPU part) or ``auto`` (:func:`resolve_photometric` with the
    training ``device``); the choice is logged.
    """
    if isinstance(image_size, bool) or not isinstance(image_size, int) or image_size < 8:
        raise ConfigError(f"image_size={image_size!r}, expected an integer >= 8")
    placement = resolve_photometric(photometric, device)
    if photometric == "auto":
        log.info(
            "views %s: photometric augmentations in the %s part (photometric=auto, training device %s)",
            name,
            placement,
            device,
        )
    return VIEWS.build(name, image_size=image_size, photometric=placement, **kw)
