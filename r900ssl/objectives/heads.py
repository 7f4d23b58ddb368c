"""Heads the objectives put on an encoder (MoCo v3's BN-MLPs, DINO's head) and their ViT embedding tricks.

>>> import torch
>>> head = DINOHead(in_dim=32, out_dim=64, hidden_dim=48, bottleneck_dim=16)
>>> head(torch.randn(3, 32)).shape
torch.Size([3, 64])
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn.utils.parametrizations import weight_norm

from r900ssl.errors import ConfigError


def moco_mlp(
    num_layers: int, in_dim: int, hidden_dim: int, out_dim: int, last_bn: bool = True
) -> nn.Sequential:
    """MoCo v3's projector / predictor MLP (MoCo v3 Sec. 4, ``_build_mlp``).

    ``Linear(bias=False)`` layers; every hidden layer is followed by BatchNorm and ReLU; the output
    layer by a BatchNorm without affine parameters when ``last_bn`` (SimCLR's design, which MoCo v3
    follows). MoCo v3 uses 3 layers for the ViT projector, 2 for the ResNet projector and the predictor,
    and drops the predictor's last BN for ResNets.
    """
    if num_layers < 1:
        raise ConfigError(f"an MLP needs >= 1 layer, got {num_layers}")
    layers: list[nn.Module] = []
    for i in range(num_layers):
        d_in = in_dim if i == 0 else hidden_dim
        d_out = out_dim if i == num_layers - 1 else hidden_dim
        layers.append(nn.Linear(d_in, d_out, bias=False))
        if i < num_layers - 1:
            layers += [nn.BatchNorm1d(d_out), nn.ReLU(inplace=True)]
        elif last_bn:
            layers.append(nn.BatchNorm1d(d_out, affine=False))
    return nn.Sequential(*layers)


class DINOHead(nn.Module):
    """DINO's projection head (DINO Sec. 3.1 and App. "Projection head").

    A 3-layer MLP (hidden 2048, GELU, no BN by default) to a 256-d bottleneck, L2 normalisation, then a
    weight-normalised linear layer without bias to ``out_dim`` (65536) logits. With ``norm_last_layer``
    the weight-norm magnitude ``g`` is fixed at 1 (DINO's default, more stable).
    """

    def __init__(
        self,
        in_dim: int,
        out_dim: int = 65536,
        hidden_dim: int = 2048,
        bottleneck_dim: int = 256,
        num_layers: int = 3,
        use_bn: bool = False,
        norm_last_layer: bool = True,
    ):
        super().__init__()
        if num_layers < 1:
            raise ConfigError(f"DINO head needs >= 1 layer, got {num_layers}")
        if num_layers == 1:
            self.mlp: nn.Module = nn.Linear(in_dim, bottleneck_dim)
        else:
            layers: list[nn.Module] = [nn.Linear(in_dim, hidden_dim)]
            for _ in range(num_layers - 2):
                layers += [nn.BatchNorm1d(hidden_dim)] if use_bn else []
                layers += [nn.GELU(), nn.Linear(hidden_dim, hidden_dim)]
            layers += [nn.BatchNorm1d(hidden_dim)] if use_bn else []
            layers += [nn.GELU(), nn.Linear(hidden_dim, bottleneck_dim)]
            self.mlp = nn.Sequential(*layers)
        self.apply(self._init_weights)
        self.last_layer = weight_norm(nn.Linear(bottleneck_dim, out_dim, bias=False))
        magnitude = self.last_layer.parametrizations.weight.original0
        with torch.no_grad():
            magnitude.fill_(1.0)
        magnitude.requires_grad_(not norm_last_layer)

    @staticmethod
    def _init_weights(m: nn.Module) -> None:
        if isinstance(m, nn.Linear):
            nn.init.trunc_normal_(m.weight, std=0.02)
            if m.bias is not None:
                nn.init.zeros_(m.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.mlp(x)
        # eps as DINO: fp16 features of the bottleneck may be tiny.
        x = nn.functional.normalize(x, dim=-1, p=2, eps=1.0e-6 if x.dtype == torch.float16 else 1.0e-12)
        return self.last_layer(x)


def freeze_patch_embedding(backbone: nn.Module, reinit: bool = True) -> None:
    """MoCo v3's stability trick (Sec. 4.2): a random, fixed patch projection.

    With ``reinit`` the projection is first drawn as MoCo v3's ViT does (uniform +-sqrt(6 / (3 p^2 + D)),
    xavier as a linear layer); without it (continued pre-training) the loaded weights are kept. Either
    way its gradient is stopped.
    """
    proj = backbone.patch_embed.proj
    if reinit:
        w = proj.weight
        bound = math.sqrt(6.0 / float(w.shape[1] * w.shape[2] * w.shape[3] + w.shape[0]))
        with torch.no_grad():
            nn.init.uniform_(w, -bound, bound)
            if proj.bias is not None:
                nn.init.zeros_(proj.bias)
    for p in proj.parameters():
        p.requires_grad_(False)
