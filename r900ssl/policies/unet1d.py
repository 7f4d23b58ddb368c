"""Conditional 1-D temporal UNet with FiLM conditioning, the noise predictor of Diffusion Policy.

Chi et al., "Diffusion Policy: Visuomotor Policy Learning via Action Diffusion" (RSS 2023), Sec. III-B
and Fig. 3: a 1-D convolutional UNet over the action sequence ``(B, T, action_dim)``; every residual
block is conditioned on the diffusion step embedding concatenated with the observation features
through FiLM (a per-channel scale and bias predicted from the condition, ``cond_predict_scale=True``).

>>> import torch
>>> net = ConditionalUnet1D(action_dim=5, global_cond_dim=10, down_dims=(16, 32), step_embed_dim=8)
>>> net(torch.zeros(2, 16, 5), torch.tensor([0, 99]), torch.zeros(2, 10)).shape
torch.Size([2, 16, 5])
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor, nn

from r900ssl.errors import ConfigError


class SinusoidalStepEmbedding(nn.Module):
    """Transformer-style sinusoidal embedding of the (integer) diffusion step, ``(B,) -> (B, dim)``."""

    def __init__(self, dim: int):
        super().__init__()
        if dim < 4 or dim % 2:
            raise ConfigError(f"step_embed_dim must be an even number >= 4, got {dim}")
        self.dim = dim

    def forward(self, steps: Tensor) -> Tensor:
        half = self.dim // 2
        freqs = torch.exp(torch.arange(half, device=steps.device) * (-math.log(10000.0) / (half - 1)))
        angles = steps.float()[:, None] * freqs[None, :]
        return torch.cat([angles.sin(), angles.cos()], dim=-1)


class Conv1dBlock(nn.Sequential):
    """Conv1d -> GroupNorm -> Mish, length-preserving."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int, n_groups: int):
        if out_channels % n_groups:
            raise ConfigError(f"channel count {out_channels} is not divisible by n_groups={n_groups}")
        super().__init__(
            nn.Conv1d(in_channels, out_channels, kernel_size, padding=kernel_size // 2),
            nn.GroupNorm(n_groups, out_channels),
            nn.Mish(),
        )


class FiLMResidualBlock1d(nn.Module):
    """Two conv blocks; between them the condition modulates every channel: ``h <- scale * h + bias``.

    FiLM (Perez et al. 2018) as used by Diffusion Policy: ``(scale, bias) = Linear(Mish(cond))``.
    """

    def __init__(self, in_channels: int, out_channels: int, cond_dim: int, kernel_size: int, n_groups: int):
        super().__init__()
        self.out_channels = out_channels
        self.conv1 = Conv1dBlock(in_channels, out_channels, kernel_size, n_groups)
        self.conv2 = Conv1dBlock(out_channels, out_channels, kernel_size, n_groups)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * out_channels))
        self.residual = (
            nn.Conv1d(in_channels, out_channels, 1) if in_channels != out_channels else nn.Identity()
        )

    def forward(self, x: Tensor, cond: Tensor) -> Tensor:
        h = self.conv1(x)
        scale, bias = self.film(cond).view(-1, 2, self.out_channels, 1).unbind(dim=1)
        h = self.conv2(scale * h + bias)
        return h + self.residual(x)


class ConditionalUnet1D(nn.Module):
    """The noise predictor ``eps_theta(a_t, t, cond)`` of Diffusion Policy (CNN-based variant).

    Args:
        action_dim: size of one action (the UNet's input and output channels).
        global_cond_dim: size of the observation condition (features of all observation steps, flat).
        step_embed_dim: size of the diffusion step embedding (sinusoidal -> MLP).
        down_dims: channels of each UNet level; the sequence is halved between levels, so the
            prediction horizon must be divisible by ``2 ** (len(down_dims) - 1)``.
        kernel_size: temporal kernel of every conv block.
        n_groups: GroupNorm groups in every conv block.
    """

    def __init__(
        self,
        action_dim: int,
        global_cond_dim: int,
        step_embed_dim: int = 128,
        down_dims: Sequence[int] = (512, 1024, 2048),
        kernel_size: int = 5,
        n_groups: int = 8,
    ):
        super().__init__()
        down_dims = [int(d) for d in down_dims]
        if not down_dims:
            raise ConfigError("down_dims must list at least one channel count, got []")
        if kernel_size % 2 == 0:
            raise ConfigError(f"kernel_size must be odd (length-preserving padding), got {kernel_size}")
        self.down_dims = tuple(down_dims)
        self.step_encoder = nn.Sequential(
            SinusoidalStepEmbedding(step_embed_dim),
            nn.Linear(step_embed_dim, 4 * step_embed_dim),
            nn.Mish(),
            nn.Linear(4 * step_embed_dim, step_embed_dim),
        )
        cond_dim = step_embed_dim + global_cond_dim
        block = lambda cin, cout: FiLMResidualBlock1d(cin, cout, cond_dim, kernel_size, n_groups)

        levels = list(zip([action_dim] + down_dims[:-1], down_dims))
        self.down = nn.ModuleList()
        for i, (cin, cout) in enumerate(levels):
            last = i == len(levels) - 1
            self.down.append(
                nn.ModuleList(
                    [
                        block(cin, cout),
                        block(cout, cout),
                        nn.Identity() if last else nn.Conv1d(cout, cout, 3, stride=2, padding=1),
                    ]
                )
            )
        self.mid = nn.ModuleList([block(down_dims[-1], down_dims[-1]), block(down_dims[-1], down_dims[-1])])
        self.up = nn.ModuleList()
        for cin, cout in reversed(levels[1:]):
            # Input: the deeper level's output concatenated with this level's skip connection.
            self.up.append(
                nn.ModuleList(
                    [
                        block(2 * cout, cin),
                        block(cin, cin),
                        nn.ConvTranspose1d(cin, cin, 4, stride=2, padding=1),
                    ]
                )
            )
        self.final = nn.Sequential(
            Conv1dBlock(down_dims[0], down_dims[0], kernel_size, n_groups),
            nn.Conv1d(down_dims[0], action_dim, 1),
        )

    @property
    def horizon_multiple(self) -> int:
        """The prediction horizon must be a multiple of this (one halving per level below the top)."""
        return 2 ** (len(self.down_dims) - 1)

    def forward(self, sample: Tensor, timestep: Tensor | int, global_cond: Tensor) -> Tensor:
        """``sample (B, T, action_dim)``, ``timestep`` scalar or ``(B,)``, ``global_cond (B, C)`` -> ``(B, T, action_dim)``."""
        batch = sample.shape[0]
        if sample.shape[1] % self.horizon_multiple:
            raise ConfigError(
                f"horizon {sample.shape[1]} is not a multiple of {self.horizon_multiple} "
                f"(one halving per UNet level, down_dims={list(self.down_dims)})"
            )
        steps = torch.as_tensor(timestep, device=sample.device)
        steps = steps.reshape(-1).expand(batch) if steps.numel() == 1 else steps
        cond = torch.cat([self.step_encoder(steps), global_cond], dim=-1)

        x = sample.transpose(1, 2)
        skips = []
        for res1, res2, downsample in self.down:
            x = res2(res1(x, cond), cond)
            skips.append(x)
            x = downsample(x)
        for res in self.mid:
            x = res(x, cond)
        for res1, res2, upsample in self.up:
            x = torch.cat([x, skips.pop()], dim=1)
            x = upsample(res2(res1(x, cond), cond))
        return self.final(x).transpose(1, 2)
