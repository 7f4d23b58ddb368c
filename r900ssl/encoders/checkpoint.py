"""Export encoder weights (``save_encoder``) and load them back as an :class:`Encoder` (``load_encoder``).

Export: a plain timm ``state_dict`` of the backbone, loadable with
``timm.create_model(timm_name, num_classes=0, **timm_kwargs).load_state_dict(...)`` and no r900ssl, plus
``<path>.json`` with the architecture and the run's metadata (objective, data, steps, config hash).
Reading any supported checkpoint layout is :mod:`r900ssl.encoders.weights`.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from r900ssl.encoders.encoder import Encoder
from r900ssl.encoders.weights import EXPORT_FORMAT, load_backbone_weights, metadata_path, read_metadata
from r900ssl.encoders.zoo import build_encoder, count_parameters
from r900ssl.errors import ConfigError, DataError
from r900ssl.io import atomic_torch_save, atomic_write_text, to_plain


def save_encoder(path: str | os.PathLike, encoder: Encoder, meta: Mapping[str, Any] | None = None) -> Path:
    """Write ``encoder.backbone.state_dict()`` to ``path`` and its metadata to ``<path>.json``, atomically.

    ``meta`` should name ``objective``, ``data``, ``steps`` and ``config_hash``; missing ones are recorded
    as ``null``. Everything in it must be JSON-serialisable.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = dict(meta or {})
    for key in ("objective", "data", "steps", "config_hash"):
        meta.setdefault(key, None)
    record = {
        "format": EXPORT_FORMAT,
        "encoder": encoder.name,
        "encoder_kwargs": encoder.build_kwargs,
        "timm_model": encoder.timm_name,
        "timm_kwargs": encoder.timm_kwargs,
        "feature_dim": encoder.feature_dim,
        "image_size": encoder.image_size,
        "patch_size": encoder.patch_size,
        "mean": list(encoder.mean),
        "std": list(encoder.std),
        "num_params": count_parameters(encoder.backbone),
        "meta": meta,
    }
    try:
        text = json.dumps(to_plain(record, fallback=_not_json), indent=2)
    except TypeError as err:
        raise ConfigError(f"encoder metadata is not JSON-serialisable: {err}") from None
    state = {k: v.detach().cpu().contiguous() for k, v in encoder.backbone.state_dict().items()}
    atomic_torch_save(state, path)
    atomic_write_text(metadata_path(path), text + "\n")
    return path


def _not_json(value: Any) -> Any:
    raise TypeError(f"{type(value).__name__} value {value!r}")


def load_encoder(path: str | os.PathLike, name: str | None = None, **kwargs: Any) -> Encoder:
    """Load an encoder.

    * an r900ssl export (``<path>.json`` exists): rebuilt from its metadata, loaded strictly;
      ``encoder.meta`` holds the run's metadata.
    * any other supported checkpoint: pass ``name`` (and e.g. ``num_heads=6`` for DINO/timm ViT-S).
    """
    if metadata_path(path).exists() and name is None:
        record = read_metadata(path)
        build = dict(record["encoder_kwargs"], **kwargs)
        encoder = build_encoder(record["encoder"], **build)
        load_backbone_weights(encoder, path)
        encoder.meta = dict(record.get("meta") or {})
        return encoder
    if name is None:
        raise DataError(
            f"no metadata {str(metadata_path(path))!r} next to {os.fspath(path)!r}; pass the encoder name "
            "(e.g. load_encoder(path, 'vit_small', num_heads=6)) for timm/MAE/MoCo v3/DINO checkpoints"
        )
    encoder = build_encoder(name, pretrained=os.fspath(path), **kwargs)
    encoder.meta = {}
    return encoder
