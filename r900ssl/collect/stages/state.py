"""The on-disk state of a collection run: ``run_dir/state.json``, one entry per stage."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from r900ssl.collect.store import read_json, write_json_atomic
from r900ssl.errors import DataError, R900Error

STATE_FORMAT = "r900ssl-collect/1"


class RunState:
    """``run_dir/state.json``: the phase and counters of every stage. Rewritten atomically on change;
    counters are a cache, the episode files are the truth."""

    def __init__(self, run_dir: Path):
        self.path = Path(run_dir) / "state.json"
        if self.path.exists():
            data = read_json(self.path)
            if data.get("format") != STATE_FORMAT:
                raise DataError(
                    f"{str(self.path)!r} has format {data.get('format')!r}; expected {STATE_FORMAT!r}"
                )
        else:
            data = {"format": STATE_FORMAT, "stages": {}}
        self.data = data

    def stage(self, name: str) -> dict[str, Any]:
        return self.data["stages"].get(name, {})

    def update(self, name: str, **values) -> None:
        self.data["stages"].setdefault(name, {}).update(values)
        write_json_atomic(self.path, self.data)


def best_policy_stage(run_dir: Path, candidates: list[str], state: RunState) -> str:
    """The finished stage among ``candidates`` whose policy collected with the highest success rate."""
    rates = {}
    for name in candidates:
        st = state.stage(name)
        if st.get("phase") == "done" and st.get("episodes"):
            rates[name] = st["successes"] / st["episodes"]
    if not rates:
        raise R900Error(
            f"no finished stage among {candidates} to take the policy from; run one of them first"
        )
    return max(candidates, key=lambda n: (rates.get(n, -1.0), -candidates.index(n)))
