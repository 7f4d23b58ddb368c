"""Policy heads on (frozen) encoders. Each module in this package registers its heads in ``POLICIES``.

>>> from r900ssl.policies import build_policy  # doctest: +SKIP
>>> policy = build_policy("bc_gmm", feature_dim=384, num_modes=5)  # doctest: +SKIP
"""

from __future__ import annotations

import importlib
import pkgutil

from r900ssl.registry import Registry

POLICIES = Registry("policy")


def load_all() -> Registry:
    """Import every module of this package so that each one's ``@POLICIES.register`` has run."""
    for info in pkgutil.iter_modules(__path__):
        importlib.import_module(f"{__name__}.{info.name}")
    return POLICIES


def build_policy(name: str, /, **kwargs):
    return load_all().build(name, **kwargs)
