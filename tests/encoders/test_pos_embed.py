"""``pos_embed=sincos``: a random-init ViT with MAE's and MoCo v3's fixed 2-D sin-cos position embedding."""

import pytest
import torch

from r900ssl.encoders import build_encoder
from r900ssl.encoders.posembed import sincos_pos_embed_2d
from r900ssl.errors import ConfigError


def test_sincos_vit_holds_the_fixed_embedding_frozen_and_records_it(tmp_path):
    torch.manual_seed(0)
    learned = build_encoder("vit_tiny")
    torch.manual_seed(0)
    fixed = build_encoder("vit_tiny", pos_embed="sincos")
    grid = tuple(learned.backbone.patch_embed.grid_size)
    expected = sincos_pos_embed_2d(192, grid, num_prefix=1)
    assert torch.equal(fixed.backbone.pos_embed.detach(), expected)
    assert not fixed.backbone.pos_embed.requires_grad
    assert float(learned.backbone.pos_embed.detach().std()) < 0.05 < float(expected.std())  # timm: std 0.02; sin-cos: ~0.7
    # everything but the position embedding is the same draw
    other = {k for k, v in fixed.backbone.state_dict().items() if not torch.equal(v, learned.backbone.state_dict()[k])}
    assert other == {"pos_embed"}
    assert fixed.build_kwargs["pos_embed"] == "sincos" and "pos_embed" not in learned.build_kwargs


def test_unknown_pos_embed_is_one_line():
    with pytest.raises(ConfigError, match="unknown pos_embed 'rope' for encoder 'vit_tiny'; choices: learned, sincos"):
        build_encoder("vit_tiny", pos_embed="rope")
