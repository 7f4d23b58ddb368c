"""Typed options: one dataclass per configurable part (a policy head, an SSL objective), as LeRobot's
``ACTConfig``.

An :class:`Options` subclass holds every option with its default and, on the line under it, a
docstring saying what it is for; ``__post_init__`` refuses a bad value in one line
(:class:`~r900ssl.errors.ConfigError`). The same class is three things at once:

- what the part is built from (:meth:`Options.from_dict`: an unknown option is a one-line error naming
  the choices);
- what its checkpoint or export stores (:meth:`Options.to_dict`, plain values), so a file written before a
  newer option existed still loads, with that option's default;
- the Hydra structured schema of its YAML (:func:`register_schema` stores ``<group>/<owner>_schema``,
  which ``r900ssl/configs/<group>/<owner>.yaml`` lists first in its defaults), so a misspelt key fails
  when the config is composed, before anything runs.

>>> from dataclasses import dataclass
>>> @dataclass
... class MyOptions(Options):
...     owner = "my_head"
...     width: int = 8
...     \"\"\"hidden units\"\"\"
>>> MyOptions.from_dict({"width": 4}).width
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


@dataclass
class Options:
    """Base of every typed options class; subclasses set ``owner`` (the registry name they configure)."""

    owner: ClassVar[str] = ""

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> Options:
        """The options of these values; a key the part does not have is a one-line error."""
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise ConfigError(
                f"unknown {cls.owner or cls.__name__} option {unknown[0]!r}; choices: {', '.join(sorted(names))}"
            )
        return cls(**dict(values))

    def to_dict(self) -> dict[str, Any]:
        """Plain values (lists, dicts, numbers, strings): what a checkpoint stores."""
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


def hydra_schema(cls: type[Options], extra: list[tuple[str, Any, Any]] = ()) -> type:
    """The structured schema of ``<group>/<owner>.yaml``: ``cls``'s fields, after the ``extra`` fields
    (``(name, type, dataclasses.field(...))``) the YAML holds for others, such as the registry name."""
    hints = typing.get_type_hints(cls)
    fields = list(extra)
    for f in dataclasses.fields(cls):
        if f.default is not dataclasses.MISSING:
            default = field(default=f.default)
        else:
            default = field(default_factory=f.default_factory)  # type: ignore[arg-type]
        fields.append((f.name, _hydra_type(hints[f.name]), default))
    return dataclasses.make_dataclass(f"{cls.__name__}Schema", fields)


def register_schema(cls: type[Options], group: str, extra: list[tuple[str, Any, Any]] = ()) -> None:
    """Store ``cls``'s schema as ``<group>/<owner>_schema`` in Hydra's ConfigStore (idempotent)."""
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(group=group, name=f"{cls.owner}_schema", node=hydra_schema(cls, extra))
