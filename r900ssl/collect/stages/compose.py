"""Datasets of a stage from its part lists: Eq. 1 balancing and Eq. 2 composition over the successful
episodes of earlier stages (see :mod:`r900ssl.collect.stages`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from r900ssl.collect import balance
from r900ssl.collect.stages.spec import POSITION_SOURCES
from r900ssl.collect.store import StageStore, read_json
from r900ssl.errors import R900Error, unknown_choice


def _positions(summaries: list[dict], source: str) -> np.ndarray:
    """(n, 2) green start positions (x, y); ``estimated`` falls back to the truth when not tracked."""
    out = []
    for s in summaries:
        est = s.get("green_start_est")
        p = est if source == "estimated" and est is not None else s["green_start"]
        out.append(np.asarray(p, float)[:2])
    return np.asarray(out, float).reshape(-1, 2)


def successes(run_dir: Path, stage: str) -> list[dict]:
    return [s for s in StageStore(run_dir, stage).summaries() if s["success"]]


def resolve_parts(run_dir: Path, owner: str, parts: list[dict], positions: str = "estimated") -> list[dict]:
    """Build a dataset from a part list (see the module docstring); -> episode summaries, in order."""
    if positions not in POSITION_SOURCES:
        raise unknown_choice("balance positions", positions, POSITION_SOURCES)
    chosen: list[dict] = []
    for part in parts:
        if "dataset" in part:
            path = StageStore(run_dir, part["dataset"]).dataset_path
            if not path.exists():
                raise R900Error(
                    f"stage {owner} needs the composed dataset of stage {part['dataset']}; "
                    f"run +stage={part['dataset'].lower()} first ({str(path)!r} is missing)"
                )
            pool = read_json(path)["episodes"]
        else:
            src = str(part["from"])
            pool = successes(run_dir, src)
        need = part.get("require")
        label = part.get("dataset") or part.get("from")
        if need is not None and len(pool) < int(need):
            raise R900Error(
                f"stage {owner} needs {need} successful episodes of {label}; found {len(pool)} "
                f"(collect more: re-run +stage={str(label).lower()} with a higher target, e.g. "
                f"budget.random_successes={need})"
            )
        take = len(pool) if part.get("take") is None else int(part["take"])
        method = part.get("select", "first")
        ref = _positions(chosen, positions) if chosen else np.zeros((0, 2))
        idx = balance.select(method, _positions(pool, positions), ref, take) if pool else []
        chosen.extend(pool[int(i)] for i in idx)
    return chosen


def dataset_record(episodes: list[dict], positions: str) -> dict[str, Any]:
    p = _positions(episodes, positions)
    return {
        "episodes": episodes,
        "l1_avg": balance.l1_avg(p) if len(p) else 0.0,
        "positions": positions,
        "count": len(episodes),
    }
