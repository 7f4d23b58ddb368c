"""Encoders from timm by name, with weight export and loading of timm/MAE/MoCo v3/DINO checkpoints.

>>> from r900ssl.encoders import build_encoder, ENCODERS
>>> ENCODERS.names()
['resnet18', 'resnet50', 'resnet_tiny', 'vit_base', 'vit_small', 'vit_tiny']
>>> build_encoder("vit_tiny").image_size
64
"""

from r900ssl.encoders.checkpoint import load_encoder, save_encoder
from r900ssl.encoders.encoder import IMAGENET_MEAN, IMAGENET_STD, Encoder
from r900ssl.encoders.weights import (
    extract_backbone_state,
    load_backbone_weights,
    read_metadata,
    safe_torch_load,
)
from r900ssl.encoders.zoo import ENCODERS, build_encoder, count_parameters

__all__ = [
    "ENCODERS",
    "IMAGENET_MEAN",
    "IMAGENET_STD",
    "Encoder",
    "build_encoder",
    "count_parameters",
    "extract_backbone_state",
    "load_backbone_weights",
    "load_encoder",
    "read_metadata",
    "safe_torch_load",
    "save_encoder",
]
