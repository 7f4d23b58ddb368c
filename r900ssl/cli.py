"""Shared plumbing for the ``python -m r900ssl.<name>`` entry points.

Every entry point's primary config has a ``plugins`` key: importable module names that
:func:`friendly_errors` imports before the entry point builds anything, so that code outside the package
registers its objectives, policy heads and encoders (``@OBJECTIVES.register(...)`` runs on import) and a
config can name them. Their config files join the tree with Hydra's ``hydra.searchpath=[file://DIR]``
(docs/extending.md)::

    python -m r900ssl.pretrain plugins=[my_r900] hydra.searchpath=[file://configs] objective=my_byol recipe=my_byol
"""

from __future__ import annotations

import functools
import importlib
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import r900ssl.configs  # noqa: F401  (registers the configs' OmegaConf resolvers)
from r900ssl.errors import ConfigError, R900Error

# The Hydra config tree lives at the repository root (the package is installed editable).
CONFIG_DIR = str(Path(__file__).resolve().parents[1] / "configs")


def load_plugins(names: Any) -> list[str]:
    """Import each module named in ``names`` (a module name or a list of them); returns the names.

    A module is found on ``sys.path`` as any import is (``python -m`` puts the current directory first;
    ``PYTHONPATH`` adds others). One that fails to import is a one-line :class:`ConfigError` naming it.
    """
    if names is None:
        return []
    names = [names] if isinstance(names, str) else [str(n) for n in names]
    for name in names:
        try:
            importlib.import_module(name)
        except Exception as err:  # any failure of the user's module is reported the same way
            detail = str(err).splitlines()[0] if str(err) else ""
            raise ConfigError(
                f"plugin {name!r} failed to import: {type(err).__name__}: {detail} (plugins=[...] takes module "
                "names importable from the current directory or PYTHONPATH)"
            ) from err
    return names


def friendly_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn an :class:`R900Error` into one line on stderr and exit status 2 (no traceback).

    Before calling ``fn(cfg)`` it imports the modules of ``cfg.plugins`` (:func:`load_plugins`).
    Set ``R900_TRACEBACK=1`` to see the traceback anyway.
    """

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            cfg = args[0] if args else kwargs.get("cfg")
            if cfg is not None and hasattr(cfg, "get"):
                load_plugins(cfg.get("plugins"))
            return fn(*args, **kwargs)
        except R900Error as err:
            if os.environ.get("R900_TRACEBACK"):
                raise
            print(f"error: {err}", file=sys.stderr)
            sys.exit(2)

    return wrapper
