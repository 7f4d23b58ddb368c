"""Helpers for the objective tests: tiny encoders and sizes so that each test runs in well under a second on a CPU."""

import pytest
import torch

from r900ssl.encoders import build_encoder

IMAGE = 32  # px: 4 x 4 patches of 8 px on vit_tiny
SMALL = {
    "mae": {"decoder_dim": 32, "decoder_depth": 1, "decoder_heads": 4},
    "moco_v3": {"hidden_dim": 64, "out_dim": 32},
    "dino": {"hidden_dim": 64, "bottleneck_dim": 16, "out_dim": 64, "freeze_last_layer_steps": 0},
}


def tiny_encoder(name: str, seed: int = 0):
    torch.manual_seed(seed)
    return build_encoder(name, image_size=IMAGE)


@pytest.fixture
def vit():
    return tiny_encoder("vit_tiny")


@pytest.fixture
def resnet():
    return tiny_encoder("resnet_tiny")


def images(batch: int = 4, size: int = IMAGE, seed: int = 0) -> torch.Tensor:
    return torch.randn(batch, 3, size, size, generator=torch.Generator().manual_seed(seed))
