"""User-facing errors.

Every error a user can cause by bad input (a wrong path, a wrong shape, an unknown name) is raised as
an :class:`R900Error` whose message is one line naming the bad value and, where there is a closed set
of choices, the choices. Entry points print that line and exit with status 2 instead of a traceback.
"""

from __future__ import annotations


class R900Error(Exception):
    """An error caused by the user's input or environment; its message is meant to be read as is."""


class ConfigError(R900Error, ValueError):
    """A configuration value is unknown or out of range."""


class DataError(R900Error, ValueError):
    """Input data (episodes, shards, videos) are missing, corrupt or have the wrong shape."""


class DistSetupError(R900Error, RuntimeError):
    """The processes of a distributed run cannot form their group (too few GPUs, ranks that never join)."""


def unknown_choice(kind: str, name: object, choices) -> ConfigError:
    """Build the standard 'unknown X' error: ``unknown encoder 'vit_smal'; choices: resnet18, vit_small``."""
    listed = ", ".join(sorted(str(c) for c in choices)) or "(none registered)"
    return ConfigError(f"unknown {kind} {name!r}; choices: {listed}")
