"""The base class every objective shares: batch checking, the encoder to export, EMA helpers.

An objective is a :class:`r900ssl.engine.trainer.TrainModule` built around an
:class:`r900ssl.encoders.Encoder`; the trainer calls ``training_step(batch, step)`` with
``batch = {"views": [tensor, ...]}`` (float, normalised, on the device) and the hooks
``on_after_backward`` / ``on_step_end``. ``views`` names the augmentation recipe of
``r900ssl.data.views.build_views`` the objective needs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import torch
from torch import nn

from r900ssl.engine.trainer import TrainModule, unwrap
from r900ssl.errors import ConfigError, DataError
from r900ssl.options import Options, register_schema

__all__ = ["Objective", "frozen_copy", "paired_parameters", "unwrap"]


def frozen_copy(module: nn.Module) -> nn.Module:
    """A deep copy whose parameters get no gradient: MoCo's momentum encoder, DINO's teacher.

    It stays in the same train/eval mode as its source: MoCo v3 and DINO run the key encoder / teacher
    in training mode, so BatchNorm uses batch statistics as in the references.
    """
    import copy

    twin = copy.deepcopy(unwrap(module))
    for p in twin.parameters():
        p.requires_grad_(False)
    return twin


def paired_parameters(online: Sequence[nn.Module], target: Sequence[nn.Module]):
    """Parameter lists of ``online`` and ``target`` modules in matching order, for :func:`r900ssl.engine.ema.ema_update`.

    Reads through DDP / compile wrappers, so the EMA always sees the trained weights.
    """
    src = [p for m in online for p in unwrap(m).parameters()]
    dst = [p for m in target for p in unwrap(m).parameters()]
    if len(src) != len(dst) or any(a.shape != b.shape for a, b in zip(src, dst)):
        raise RuntimeError("online and momentum networks do not have matching parameters")
    return dst, src


@dataclass
class ObjectiveConfig(Options):
    """Base of each objective's typed options (:mod:`r900ssl.options`); ``owner`` is its registry name."""


def register_objective_schema(cls: type[ObjectiveConfig]) -> None:
    """Store the objective's schema as ``objective/<name>_schema``: its fields plus the YAML's ``name``."""
    register_schema(cls, "objective", [("name", str, field(default=cls.owner))])


class Objective(TrainModule):
    """Common part of MAE, MoCo v3 and DINO. Subclasses set ``name``, ``views``, ``num_views``, and
    ``config_class`` (their :class:`ObjectiveConfig`); ``config`` holds the options as plain values."""

    name: str = ""
    config_class: type | None = None
    views: str = ""
    #: number of views the batch must hold; ``None`` for "at least ``min_views``".
    num_views: int | None = 1
    min_views: int = 1

    def __init__(self, encoder: nn.Module, config: ObjectiveConfig | None = None):
        super().__init__()
        self.config = config.to_dict() if config is not None else {}
        if not hasattr(encoder, "feature_dim") or not hasattr(encoder, "backbone"):
            raise ConfigError(
                f"objective {self.name!r} needs an r900ssl.encoders.Encoder, got {type(encoder).__name__}"
            )
        self.encoder = encoder

    def forward(self, batch: dict[str, Any], step: int = 0) -> dict[str, torch.Tensor]:
        """``training_step``, so that a DistributedDataParallel wrapper's forward reaches it."""
        return self.training_step(batch, step)

    @property
    def is_vit(self) -> bool:
        return bool(getattr(self.encoder, "is_vit", getattr(self.encoder, "patch_size", None)))

    def export_encoder(self) -> nn.Module:
        """The encoder whose weights the paper releases and R900 evaluates (MoCo: base; DINO: teacher)."""
        return self.encoder

    def collapse(self, metrics: dict[str, float]) -> str | None:
        """One line saying how training collapsed, judged from the last logged ``metrics``; ``None`` if not.

        A collapsed objective still exports an encoder, and a study would rank it as if it were trained;
        ``r900ssl.pretrain`` records this line with the export so that reports can say so.
        """
        return None

    def check_views(self, batch: dict[str, Any]) -> list[torch.Tensor]:
        """The batch's views, checked for count and shape; one-line DataError otherwise."""
        views = batch.get("views") if isinstance(batch, dict) else None
        if not isinstance(views, (list, tuple)) or not views:
            raise DataError(
                f"objective {self.name!r} expects batch={{'views': [tensors]}}, got "
                f"{type(batch).__name__} with keys {sorted(batch) if isinstance(batch, dict) else '-'}"
            )
        if self.num_views is not None and len(views) != self.num_views:
            raise DataError(
                f"objective {self.name!r} expects {self.num_views} view(s) (views={self.views!r}), got {len(views)}"
            )
        if len(views) < self.min_views:
            raise DataError(f"objective {self.name!r} expects >= {self.min_views} views, got {len(views)}")
        for i, v in enumerate(views):
            if not torch.is_tensor(v) or v.ndim != 4 or v.shape[1] != 3 or not v.is_floating_point():
                desc = tuple(v.shape) if torch.is_tensor(v) else type(v).__name__
                raise DataError(f"view {i} must be a float (B, 3, H, W) tensor, got {desc}")
        return list(views)

    def extra_repr(self) -> str:
        return f"views={self.views!r}"
