"""Readouts: how a policy head reads a frozen encoder's output (a policy option beyond R900's protocol).

R900 feeds BC-GMM the encoder's pooled vector (a ViT's class token, a ResNet's global average). A pooled
vector can discard *where* things are, and a 1 cm cube's position is what a grasp needs. A spatial
readout keeps the encoder frozen and reads its patch tokens (ViT) or last feature map (ResNet) on the
spatial grid instead:

- ``pooled`` (default, the paper's): the encoder's own vector, ``D`` numbers;
- ``keypoints``: a fixed spatial softmax per channel -- for each of the ``C`` channels the softmax over
  the ``h x w`` positions gives an expected ``(x, y)`` in [-1, 1]; ``2 C`` numbers, no trained
  parameters, so they are cached like a pooled vector;
- ``spatial_softmax``: robomimic's ``SpatialSoftmax`` (Levine et al. 2016; robomimic
  ``models/base_nets.py``): a learned 1x1 projection of the ``C`` channels to ``num_kp`` keypoint
  maps and a learned temperature, softmax over positions, expected ``(x, y)`` per keypoint; ``2 num_kp``
  numbers, trained with the head while the encoder stays frozen. The cache then holds the whole token
  grid (``h w C`` numbers a frame).
- ``attention``: attention pooling (the multi-head attention pooling of frozen-ViT probes, one learned
  query): the token grid projected to ``attn_dim`` channels, one query attends over the positions, and its
  ``attn_dim`` output is what the head reads; trained with the head on the cached grid. Unlike a spatial
  softmax it is not told where each token sits: the position must be in the tokens themselves, through
  the encoder's position embedding (a fixed sin-cos one in MAE and MoCo v3, ``encoder.pos_embed``).

>>> import torch
>>> grid = torch.zeros(2, 4 * 4, 8); grid[:, 5] = 10.0   # channel peak at row 1, column 1
>>> keypoints(grid)[0, :2]
tensor([-0.3333, -0.3333])
"""

from __future__ import annotations

import torch
from torch import nn

from r900ssl.errors import ConfigError, DataError

READOUTS = ("pooled", "keypoints", "spatial_softmax", "attention")
TRAINED_READOUTS = ("spatial_softmax", "attention")  # read the cached token grid with trained weights


def check_readout(readout: str) -> str:
    if readout not in READOUTS:
        raise ConfigError(f"unknown readout {readout!r}; choices: {', '.join(READOUTS)}")
    return readout


def grid_coords(n: int, device=None, dtype=torch.float32) -> tuple[torch.Tensor, torch.Tensor]:
    """(x, y) in [-1, 1] of each of the ``n`` positions of a square grid, row-major: two ``(n,)`` tensors."""
    side = round(n**0.5)
    if side * side != n:
        raise DataError(f"cannot lay {n} positions on a square grid")
    c = torch.linspace(-1.0, 1.0, side, device=device, dtype=dtype)
    ys, xs = torch.meshgrid(c, c, indexing="ij")
    return xs.reshape(-1), ys.reshape(-1)


def keypoints(grid: torch.Tensor, temperature: torch.Tensor | float = 1.0) -> torch.Tensor:
    """``(B, N, C)`` maps on a square grid -> ``(B, 2 C)``: softmax-expected x of each channel, then y."""
    xs, ys = grid_coords(grid.shape[1], grid.device, grid.dtype)
    att = torch.softmax(grid / temperature, dim=1)
    return torch.cat([(att * xs[None, :, None]).sum(1), (att * ys[None, :, None]).sum(1)], dim=-1)


def as_grid(grid: torch.Tensor, channels: int) -> torch.Tensor:
    """A cached ``(B, N * C)`` row back to its ``(B, N, C)`` grid; a ``(B, N, C)`` grid as it is."""
    if grid.dim() == 2:
        if grid.shape[1] % channels:
            raise DataError(f"a grid of {grid.shape[1]} numbers is not a multiple of {channels} channels")
        grid = grid.view(grid.shape[0], -1, channels)
    return grid


class SpatialSoftmaxReadout(nn.Module):
    """robomimic's SpatialSoftmax on a token grid: 1x1 projection to ``num_kp`` maps, learned temperature."""

    def __init__(self, channels: int, num_kp: int = 32, temperature: float = 1.0):
        super().__init__()
        self.channels, self.num_kp = int(channels), int(num_kp)
        self.proj = nn.Linear(self.channels, self.num_kp)  # = Conv2d(C, num_kp, 1) on the grid
        self.temperature = nn.Parameter(torch.tensor(float(temperature)))  # robomimic learnable_temperature
        self.out_dim = 2 * self.num_kp

    def forward(self, grid: torch.Tensor) -> torch.Tensor:
        """``(B, N * C)`` flattened or ``(B, N, C)`` grid -> ``(B, 2 num_kp)`` expected keypoint positions."""
        return keypoints(self.proj(as_grid(grid, self.channels)), self.temperature)


class AttentionPoolReadout(nn.Module):
    """One learned query attending over a token grid: ``(B, N * C)`` or ``(B, N, C)`` -> ``(B, dim)``."""

    def __init__(self, channels: int, dim: int = 64, heads: int = 4):
        super().__init__()
        self.channels, self.out_dim = int(channels), int(dim)
        if self.out_dim < 1 or int(heads) < 1 or self.out_dim % int(heads):
            raise ConfigError(f"attention readout: attn_dim={dim} must be a positive multiple of attn_heads={heads}")
        self.proj = nn.Linear(self.channels, self.out_dim)  # keys and values in a narrow space: cheap on CPU
        self.query = nn.Parameter(torch.randn(1, 1, self.out_dim) * 0.02)
        self.attn = nn.MultiheadAttention(self.out_dim, int(heads), batch_first=True)

    def forward(self, grid: torch.Tensor) -> torch.Tensor:
        tokens = self.proj(as_grid(grid, self.channels))
        pooled, _ = self.attn(self.query.expand(len(tokens), -1, -1), tokens, tokens, need_weights=False)
        return pooled[:, 0]


def build_readout(readout: str, channels: int, num_kp: int = 32, attn_dim: int = 64, attn_heads: int = 4) -> nn.Module:
    """The trained readout module of ``readout`` on a grid of ``channels`` (``out_dim`` numbers), or
    ``nn.Identity`` for the readouts the encoder output already is (pooled, keypoints)."""
    if check_readout(readout) == "spatial_softmax":
        return SpatialSoftmaxReadout(channels, num_kp)
    if readout == "attention":
        return AttentionPoolReadout(channels, attn_dim, attn_heads)
    return nn.Identity()
