"""Shared plumbing for the ``python -m r900ssl.<name>`` entry points."""

from __future__ import annotations

import functools
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import r900ssl.configs  # noqa: F401  (registers the configs' OmegaConf resolvers)
from r900ssl.errors import R900Error

# The Hydra config tree lives at the repository root (the package is installed editable).
CONFIG_DIR = str(Path(__file__).resolve().parents[1] / "configs")


def friendly_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn an :class:`R900Error` into one line on stderr and exit status 2 (no traceback).

    Ctrl-C outside training (which saves and stops by itself) prints ``interrupted`` and exits 130.
    Set ``R900_TRACEBACK=1`` to see the traceback anyway.
    """

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except R900Error as err:
            if os.environ.get("R900_TRACEBACK"):
                raise
            print(f"error: {err}", file=sys.stderr)
            sys.exit(2)
        except KeyboardInterrupt:
            if os.environ.get("R900_TRACEBACK"):
                raise
            print("interrupted", file=sys.stderr)
            sys.exit(130)

    return wrapper
