"""Read encoder weights out of any supported checkpoint layout (no code runs on load).

Load (``load_encoder`` / ``build_encoder(name, pretrained=path)``) accepts, besides our exports:

============  ==========================================================================
format        layout (keys shown for a ViT; ResNets alike)
============  ==========================================================================
timm          ``{"blocks.0.attn.qkv.weight": ...,  "head.weight": ...}``
MAE           ``{"model": {"blocks.0...", "decoder_blocks...", "mask_token"}, "args": Namespace}``
MoCo v3       ``{"state_dict": {"module.base_encoder.blocks.0...", "module.momentum_encoder..."}}``
DINO          backbone-only ``{"blocks.0..."}`` or full ``{"teacher": {"backbone.blocks.0...",
              "head..."}, "student": {"module.backbone..."}}``
r900ssl run   ``run_dir/checkpoints/last.pt``: ``{"module": {"<attr>.backbone.blocks.0..."}, ...}``
============  ==========================================================================

The backbone is found by key prefix: among all prefixes under which the encoder's keys appear, the one
holding the most of them wins; ties go to a DINO teacher over everything else and to anything over a
momentum/student/EMA copy (MoCo v3 and DINO evaluate the base encoder and the teacher). Heads
(classifier, projector, predictor, MAE decoder) are dropped; any other mismatch fails with one line
naming the missing and unexpected keys. Every file is read with ``torch.load(..., weights_only=True)``.
"""

from __future__ import annotations

import argparse
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from r900ssl import io
from r900ssl.encoders.encoder import Encoder
from r900ssl.errors import DataError

EXPORT_FORMAT = "r900ssl-encoder/1"
# First key components that belong to heads, not backbones: timm classifier, MoCo projector/predictor,
# MAE decoder and mask token, DINO head. They are dropped when loading a backbone.
HEAD_KEYS = frozenset(
    {
        "head",
        "fc",
        "fc_norm",
        "head_drop",
        "predictor",
        "projector",
        "mask_token",
        "decoder_embed",
        "decoder_blocks",
        "decoder_norm",
        "decoder_pred",
        "decoder_pos_embed",
        "decoder",
    }
)
_LESS_PREFERRED = ("momentum", "student", "ema", "target", "optimizer")


def metadata_path(path: str | os.PathLike) -> Path:
    """``encoder.pt`` -> ``encoder.pt.json``."""
    return Path(f"{os.fspath(path)}.json")


def safe_torch_load(path: str | os.PathLike) -> Any:
    """:func:`r900ssl.io.safe_torch_load` onto the CPU that also admits ``argparse.Namespace`` (MAE and DINO
    checkpoints store their arguments as one)."""
    return io.safe_torch_load(path, map_location="cpu", safe_globals=[argparse.Namespace])


def _flatten(
    obj: Any, prefix: str = "", out: dict[str, torch.Tensor] | None = None
) -> dict[str, torch.Tensor]:
    out = {} if out is None else out
    if isinstance(obj, torch.Tensor):
        out[prefix[:-1]] = obj
    elif isinstance(obj, Mapping):
        for key, value in obj.items():
            _flatten(value, f"{prefix}{key}.", out)
    return out


def _preference(prefix: str) -> int:
    lowered = prefix.lower()
    if "teacher" in lowered:
        return 0
    if any(word in lowered for word in _LESS_PREFERRED):
        return 2
    return 1


def find_backbone_prefix(flat: Mapping[str, torch.Tensor], target_keys: set[str]) -> tuple[str, int]:
    """The key prefix under which most of ``target_keys`` appear in ``flat``, and how many appear."""
    counts: dict[str, int] = {}
    for key in flat:
        for target in target_keys:
            if key.endswith(target):
                prefix = key[: len(key) - len(target)]
                if prefix == "" or prefix.endswith("."):
                    counts[prefix] = counts.get(prefix, 0) + 1
    if not counts:
        return "", 0
    best = min(counts, key=lambda p: (-counts[p], _preference(p), len(p)))
    return best, counts[best]


def _short(keys: list[str], limit: int = 4) -> str:
    shown = ", ".join(sorted(keys)[:limit])
    return f"{shown}, ... (+{len(keys) - limit} more)" if len(keys) > limit else shown


def extract_backbone_state(
    checkpoint: Any, encoder: Encoder, source: str = "checkpoint"
) -> dict[str, torch.Tensor]:
    """Pick the backbone's weights out of any supported checkpoint layout (see module docstring)."""
    target = encoder.backbone.state_dict()
    flat = _flatten(checkpoint)
    if not flat:
        raise DataError(f"{source} holds no tensors (expected a state_dict)")
    prefix, _ = find_backbone_prefix(flat, set(target))
    state = {k[len(prefix) :]: v for k, v in flat.items() if k.startswith(prefix)}
    unexpected = [k for k in state if k not in target and k.split(".")[0] not in HEAD_KEYS]
    missing = [k for k in target if k not in state]
    if missing or unexpected:
        parts = [f"{source} does not fit encoder {encoder.name!r} (backbone prefix {prefix!r})"]
        if missing:
            parts.append(f"{len(missing)} missing keys: {_short(missing)}")
        if unexpected:
            parts.append(f"{len(unexpected)} unexpected keys: {_short(unexpected)}")
        raise DataError("; ".join(parts))
    state = {k: state[k] for k in target}
    _fit_shapes(state, target, encoder, source)
    return state


def _fit_shapes(
    state: dict[str, torch.Tensor], target: Mapping[str, torch.Tensor], encoder: Encoder, source: str
):
    for key, ref in target.items():
        value = state[key]
        if value.shape == ref.shape:
            continue
        if key == "pos_embed" and encoder.is_vit and value.ndim == 3 and value.shape[-1] == ref.shape[-1]:
            # A checkpoint trained at another resolution: resample the patch grid as timm does.
            from timm.layers import resample_abs_pos_embed

            prefix_tokens = encoder.backbone.num_prefix_tokens
            grid = encoder.image_size // encoder.patch_size
            state[key] = resample_abs_pos_embed(value.float(), [grid, grid], num_prefix_tokens=prefix_tokens)
            continue
        raise DataError(
            f"{source} does not fit encoder {encoder.name!r}: {key} has shape {tuple(value.shape)}, "
            f"expected {tuple(ref.shape)}"
        )


def load_backbone_weights(encoder: Encoder, path: str | os.PathLike) -> Encoder:
    """Load a local checkpoint of any supported format into ``encoder.backbone`` (in place)."""
    source = f"checkpoint {os.fspath(path)!r}"
    state = extract_backbone_state(safe_torch_load(path), encoder, source)
    encoder.backbone.load_state_dict(state, strict=True)
    return encoder


def read_metadata(path: str | os.PathLike) -> dict[str, Any]:
    """The JSON ``save_encoder`` wrote next to ``path``."""
    meta_file = metadata_path(path)
    try:
        record = json.loads(meta_file.read_text())
    except FileNotFoundError:
        raise DataError(
            f"no metadata {str(meta_file)!r}; for a foreign checkpoint pass the encoder name"
        ) from None
    except json.JSONDecodeError as err:
        raise DataError(f"metadata {str(meta_file)!r} is not valid JSON: {err}") from None
    if record.get("format") != EXPORT_FORMAT:
        raise DataError(
            f"metadata {str(meta_file)!r} has format {record.get('format')!r}, expected {EXPORT_FORMAT!r}"
        )
    return record
