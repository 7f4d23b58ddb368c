"""The options every policy head shares: :class:`HeadConfig`, the base of each head's typed config
(:mod:`r900ssl.options`), and the schema registration of ``policy/<head>.yaml``.

A head's config class is what ``build_policy(name, **options)`` builds it from, what its checkpoint stores
(a checkpoint written before a newer option existed still loads, with that option's default), and the
structured schema of its YAML, which lists ``<head>_schema`` first in its defaults.
"""

from __future__ import annotations

import typing
from dataclasses import dataclass, field
from typing import Any

from r900ssl.errors import ConfigError
from r900ssl.options import Options
from r900ssl.options import register_schema as _register
from r900ssl.spec import ACTION_DIM, PROPRIO_DIM


@dataclass
class HeadConfig(Options):
    """The options every head shares: its encoder and the widths of the data."""

    encoder: dict[str, Any] = field(default_factory=dict)
    """the image encoder under the head: ``name``, ``checkpoint`` (a local file or null), ``freeze``, ``kwargs``"""
    action_dim: int = ACTION_DIM
    """numbers per action; ``train_policy`` sets it from the demonstrations (the simulator's 5 by default)"""
    proprio_dim: int = PROPRIO_DIM
    """numbers per proprio state; set from the demonstrations like ``action_dim``"""

    def __post_init__(self) -> None:
        for name in ("action_dim", "proprio_dim"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"{name}={getattr(self, name)!r}: expected a positive integer")


def register_schema(cls: type[HeadConfig]) -> None:
    """Store the head's schema as ``policy/<head>_schema``: its fields, plus the YAML's ``name`` (the
    registry key) and ``train`` (the optimisation block the trainer reads)."""
    extra = [("name", str, field(default=cls.owner)), ("train", typing.Dict[str, Any], field(default_factory=dict))]  # noqa: UP006
    _register(cls, "policy", extra)
