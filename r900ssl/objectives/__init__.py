"""Self-supervised objectives R900 compares (Sec. III-B): MAE, MoCo v3 and DINO.

Each module of this package registers its objective in ``OBJECTIVES``; :func:`build_objective` wraps an
encoder into a trainable module whose ``views`` attribute names the augmentation recipe it needs.

>>> from r900ssl.encoders import build_encoder  # doctest: +SKIP
>>> objective = build_objective("moco_v3", build_encoder("vit_small"), temperature=0.2)  # doctest: +SKIP
>>> objective.views  # doctest: +SKIP
'moco_v3'
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil

from r900ssl.errors import ConfigError
from r900ssl.registry import Registry

OBJECTIVES = Registry("objective")


def load_all() -> Registry:
    """Import every module of this package so that each one's ``@OBJECTIVES.register`` has run."""
    for info in pkgutil.iter_modules(__path__):
        importlib.import_module(f"{__name__}.{info.name}")
    return OBJECTIVES


def build_objective(name: str, /, encoder, **cfg):
    """Build objective ``name`` around ``encoder`` with the options of ``r900ssl/configs/objective/<name>.yaml``.

    A key ``name`` in ``cfg`` (the config's own) is ignored. An objective with a typed config
    (``config_class``, an :class:`~r900ssl.objectives.base.ObjectiveConfig`) checks its options there; one
    without (a plugin's) is checked against its keyword-only arguments. Either way an unknown option fails
    with the list of the objective's options, so a typo in a config is an error, not a silent default.
    """
    factory = load_all().get(name)
    cfg = {k: v for k, v in cfg.items() if k != "name"}
    if getattr(factory, "config_class", None) is not None:
        factory.config_class.from_dict(cfg)
        return factory(encoder, **cfg)
    params = inspect.signature(factory).parameters
    options = [p for p in params if p != "encoder" and params[p].kind is inspect.Parameter.KEYWORD_ONLY]
    unknown = sorted(set(cfg) - set(options))
    if unknown:
        raise ConfigError(
            f"unknown option {unknown[0]!r} for objective {name!r}; options: {', '.join(options)}"
        )
    return factory(encoder, **cfg)


__all__ = ["OBJECTIVES", "build_objective", "load_all"]
