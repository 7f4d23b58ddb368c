"""A stage's configuration (``r900ssl/configs/stage/<name>.yaml``) and its part lists, checked on load."""

from __future__ import annotations

from dataclasses import dataclass, field

from r900ssl.collect import balance
from r900ssl.collect.actors import COLLECTORS
from r900ssl.errors import ConfigError, unknown_choice

PHASES = ("train", "collect", "compose", "done")
SUBTASKS = ("grasp", "full")
POSITION_SOURCES = ("estimated", "true")


@dataclass
class StageSpec:
    """One stage, from ``r900ssl/configs/stage/<name>.yaml``."""

    name: str
    subtask: str
    collector: str
    target_successes: int | None
    max_episodes: int
    seed_base: int
    max_steps: int
    train_on: list[dict] = field(default_factory=list)
    compose: list[dict] = field(default_factory=list)
    policy_from: list[str] = field(default_factory=list)

    @classmethod
    def from_config(cls, cfg) -> StageSpec:
        cfg = dict(cfg)
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(cfg) - known)
        if unknown:
            raise ConfigError(f"unknown stage key {unknown[0]!r}; choices: {', '.join(sorted(known))}")
        missing = sorted(
            {"name", "subtask", "collector", "max_episodes", "seed_base", "max_steps"} - set(cfg)
        )
        if missing:
            raise ConfigError(
                f"stage config lacks {missing[0]!r}; did you pass +stage=<name> (e.g. +stage=s1)?"
            )
        spec = cls(
            name=str(cfg["name"]),
            subtask=str(cfg["subtask"]),
            collector=str(cfg["collector"]),
            target_successes=None if cfg.get("target_successes") is None else int(cfg["target_successes"]),
            max_episodes=int(cfg["max_episodes"]),
            seed_base=int(cfg["seed_base"]),
            max_steps=int(cfg["max_steps"]),
            train_on=[dict(p) for p in cfg.get("train_on") or []],
            compose=[dict(p) for p in cfg.get("compose") or []],
            policy_from=[str(s) for s in cfg.get("policy_from") or []],
        )
        if spec.subtask not in SUBTASKS:
            raise unknown_choice("stage subtask", spec.subtask, SUBTASKS)
        if spec.collector not in COLLECTORS:
            raise unknown_choice("collector", spec.collector, COLLECTORS)
        if spec.max_episodes < 1:
            raise ConfigError(f"stage.max_episodes must be >= 1; found {spec.max_episodes}")
        if spec.target_successes is not None and spec.target_successes < 1:
            raise ConfigError(f"stage.target_successes must be >= 1 or null; found {spec.target_successes}")
        if spec.collector != "random_grasp" and not (spec.train_on or spec.policy_from):
            raise ConfigError(
                f"stage {spec.name}: collector {spec.collector!r} needs train_on or policy_from"
            )
        for part in [*spec.train_on, *spec.compose]:
            _check_part(spec.name, part)
        return spec

    @property
    def trains(self) -> bool:
        return bool(self.train_on)


_PART_KEYS = {"from", "dataset", "take", "select", "require"}


def _check_part(stage: str, part: dict) -> None:
    unknown = sorted(set(part) - _PART_KEYS)
    if unknown:
        raise ConfigError(
            f"stage {stage}: unknown part key {unknown[0]!r}; choices: {', '.join(sorted(_PART_KEYS))}"
        )
    if ("from" in part) == ("dataset" in part):
        raise ConfigError(f"stage {stage}: a part needs exactly one of 'from' or 'dataset'; found {part}")
    if part.get("select", "first") not in balance.SELECTORS:
        raise unknown_choice("balance method", part.get("select"), balance.SELECTORS)
