"""Typed options of a policy head: one dataclass per head, as LeRobot's ``ACTConfig``.

A head's config class (a :class:`HeadConfig`) holds every option with its default and, right under it,
a docstring saying what it is for; ``__post_init__`` refuses a bad value in one line
(:class:`~r900ssl.errors.ConfigError`). The same class is three things at once:

- what the head is built from (``build_policy(name, **options)`` goes through :meth:`HeadConfig.from_dict`,
  so an unknown option is a one-line error naming the choices);
- what its checkpoint stores (:meth:`HeadConfig.to_dict`, plain values), so a checkpoint rebuilds the head
  and one written before a newer option existed still loads, with that option's default;
- the Hydra structured schema of its YAML (:func:`register_schema` stores ``policy/<name>_schema``, which
  ``r900ssl/configs/policy/<name>.yaml`` lists first in its defaults), so a misspelt ``policy.*`` key
  fails when the config is composed, before anything runs.

>>> from dataclasses import dataclass
>>> @dataclass
... class MyConfig(HeadConfig):
...     head = "my_head"
...     width: int = 8
...     \"\"\"hidden units\"\"\"
>>> MyConfig.from_dict({"width": 4}).width
4
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import itertools
import textwrap
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

from r900ssl.errors import ConfigError
from r900ssl.io import to_plain
from r900ssl.spec import ACTION_DIM, PROPRIO_DIM


@dataclass
class HeadConfig:
    """The options every head shares: its encoder and the widths of the data."""

    head: ClassVar[str] = ""  # the head's registry name (messages, the schema's name)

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

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> HeadConfig:
        """The config of these options; an option the head does not have is a one-line error."""
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise ConfigError(f"unknown {cls.head or cls.__name__} option {unknown[0]!r}; choices: {', '.join(sorted(names))}")
        return cls(**dict(values))

    def to_dict(self) -> dict[str, Any]:
        """Plain values (lists, dicts, numbers, strings): what the head's checkpoint stores."""
        return to_plain(dataclasses.asdict(self))


def field_docs(cls: type) -> dict[str, str]:
    """``{field: docstring}`` of a dataclass and its bases: the string literal under each field."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        except (OSError, TypeError):
            continue
        body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
        for node, after in itertools.pairwise(body):
            if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)
                    and isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant)
                    and isinstance(after.value.value, str)):  # fmt: skip
                docs[node.target.id] = " ".join(after.value.value.split())
    return docs


def _hydra_type(hint: Any) -> Any:
    """A type OmegaConf's structured configs accept for ``hint``: ``X | None`` -> ``Optional[X]``,
    built-in generics -> ``typing`` ones, a union of several types -> ``Any``."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (types.UnionType, typing.Union):
        rest = [a for a in args if a is not type(None)]
        if len(rest) == 1:
            inner = _hydra_type(rest[0])
            return typing.Optional[inner] if type(None) in args else inner  # noqa: UP045 (OmegaConf wants it)
        return Any
    if origin in (list, tuple):
        return typing.List[_hydra_type(args[0]) if args else Any]  # noqa: UP006
    if origin is dict:
        return typing.Dict[str, Any]  # noqa: UP006
    return hint


def hydra_schema(cls: type[HeadConfig]) -> type:
    """The structured schema of ``policy/<head>.yaml``: the head's fields plus ``name`` (its registry key)
    and ``train`` (the optimisation block the trainer reads)."""
    hints = typing.get_type_hints(cls)
    fields = [("name", str, field(default=cls.head)), ("train", typing.Dict[str, Any], field(default_factory=dict))]  # noqa: UP006
    for f in dataclasses.fields(cls):
        if f.default is not dataclasses.MISSING:
            default = field(default=f.default)
        else:
            default = field(default_factory=f.default_factory)  # type: ignore[arg-type]
        fields.append((f.name, _hydra_type(hints[f.name]), default))
    return dataclasses.make_dataclass(f"{cls.__name__}Schema", fields)


def register_schema(cls: type[HeadConfig]) -> None:
    """Store the head's schema as ``policy/<head>_schema`` in Hydra's ConfigStore (idempotent)."""
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(group="policy", name=f"{cls.head}_schema", node=hydra_schema(cls))
