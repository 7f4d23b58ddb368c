"""A name -> factory registry, as timm's ``@register_model``.

A config names a thing by string; the registry finds it; an unknown name fails with the list of
known ones.

>>> ENCODERS = Registry("encoder")
>>> @ENCODERS.register("tiny")
... def tiny(**kw): return ("tiny", kw)
>>> ENCODERS.build("tiny", width=3)
('tiny', {'width': 3})
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

from r900ssl.errors import unknown_choice


class Registry:
    def __init__(self, kind: str):
        self.kind = kind
        self._entries: dict[str, Callable[..., Any]] = {}

    def register(self, name: str | None = None) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
        def decorator(fn: Callable[..., Any]) -> Callable[..., Any]:
            key = name or fn.__name__
            if key in self._entries and self._entries[key] is not fn:
                raise ValueError(f"{self.kind} {key!r} is registered twice")
            self._entries[key] = fn
            return fn

        return decorator

    def get(self, name: str) -> Callable[..., Any]:
        try:
            return self._entries[name]
        except KeyError:
            raise unknown_choice(self.kind, name, self._entries) from None

    def build(self, name: str, /, **kwargs: Any) -> Any:
        return self.get(name)(**kwargs)

    def names(self) -> list[str]:
        return sorted(self._entries)

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())
