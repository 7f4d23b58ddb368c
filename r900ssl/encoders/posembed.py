"""Fixed 2-D sin-cos position embeddings of ViTs (MAE; MoCo v3's ViTs).

A ViT encodes *where* a patch is only through its position embedding. timm initialises a learned one
with std 0.02, so a random-init ViT's tokens carry their position faintly, while MAE and MoCo v3 fix it
to sin-cos waves of unit amplitude; ``build_encoder(..., pos_embed="sincos")`` gives a random-init ViT the
same fixed embedding (the control that separates the recipe's embedding from what pre-training learns).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from r900ssl.errors import ConfigError

POS_EMBEDS = ("learned", "sincos")  # timm's trained-from-std-0.02 embedding | the fixed sin-cos one


def sincos_pos_embed_2d(dim: int, grid: tuple[int, int], num_prefix: int = 0) -> torch.Tensor:
    """Fixed 2-D sin-cos position embedding ``(1, num_prefix + gh*gw, dim)``, MAE's ``get_2d_sincos_pos_embed``.

    Half of the channels encode the row, half the column, each as ``[sin(pos * w), cos(pos * w)]`` with
    ``w = 1 / 10000^(i / (dim/4))``; prefix tokens (the class token) get zeros. MAE uses it in encoder and
    decoder, MoCo v3 in its ViTs (both frozen).
    """
    if dim % 4:
        raise ConfigError(f"sin-cos position embedding needs a dimension divisible by 4, got {dim}")
    gh, gw = grid
    omega = 1.0 / 10000 ** (np.arange(dim // 4, dtype=np.float64) / (dim / 4.0))
    rows, cols = np.meshgrid(np.arange(gh, dtype=np.float64), np.arange(gw, dtype=np.float64), indexing="ij")

    def encode(pos: np.ndarray) -> np.ndarray:
        out = np.einsum("m,d->md", pos.reshape(-1), omega)
        return np.concatenate([np.sin(out), np.cos(out)], axis=1)

    # MAE's meshgrid puts the column (w) coordinate first.
    emb = np.concatenate([encode(cols), encode(rows)], axis=1)
    emb = np.concatenate([np.zeros((num_prefix, dim)), emb], axis=0)
    return torch.from_numpy(emb).float().unsqueeze(0)


def fix_sincos_pos_embed(backbone: nn.Module, reinit: bool = True) -> None:
    """A ViT's position embedding made the frozen 2-D sin-cos one (MAE, MoCo v3); ``reinit=False`` freezes it as loaded."""
    if backbone.pos_embed is None:
        return
    if reinit:
        n_prefix = 0 if backbone.no_embed_class else backbone.num_prefix_tokens
        grid = tuple(int(g) for g in backbone.patch_embed.grid_size)
        with torch.no_grad():
            backbone.pos_embed.copy_(sincos_pos_embed_2d(backbone.embed_dim, grid, n_prefix))
    backbone.pos_embed.requires_grad_(False)
