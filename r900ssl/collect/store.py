"""Where a bootstrapping run keeps its episodes and its stage state (crash-safe, resumable).

Layout of ``run_dir``::

    state.json                       the stage state machine (written atomically)
    stages/<S>/episodes/ep_000000.hdf5   episode k of stage S, seed = seed_base + k; one file each
    stages/<S>/policy.pt             the stage's data-collection policy pi_S (policy stages)
    stages/<S>/train/                the trainer's run folder (checkpoints: training resumes)
    stages/<S>/dataset.json          the stage's composed dataset D_S (episode files + L1_avg)

An episode file is written by :class:`EpisodeWriter` to a temporary name and renamed when complete,
so a file under its final name is always whole and is never rewritten; a kill during an episode
leaves at most a ``*.tmp-*`` file, which :meth:`StageStore.clean` removes before collection resumes.
Episode ``k`` is re-run with the same seed, so resuming neither loses nor duplicates episodes.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from r900ssl.errors import DataError
from r900ssl.io import TMP_MARK
from r900ssl.io import atomic_write_json as write_json_atomic  # noqa: F401 - the stage code imports it here

_EPISODE_RE = re.compile(r"^ep_(\d{6})\.hdf5$")


def read_json(path: Path) -> Any:
    try:
        with open(path) as f:
            return json.load(f)
    except json.JSONDecodeError as err:
        raise DataError(f"{str(path)!r} is not valid JSON ({err.msg} at line {err.lineno})") from None


class StageStore:
    """The folder of one stage inside a run."""

    def __init__(self, run_dir: str | os.PathLike, stage: str):
        self.stage = stage
        self.root = Path(run_dir) / "stages" / stage
        self.episodes_dir = self.root / "episodes"
        self.policy_path = self.root / "policy.pt"
        self.train_dir = self.root / "train"
        self.dataset_path = self.root / "dataset.json"

    def episode_path(self, k: int) -> Path:
        return self.episodes_dir / f"ep_{k:06d}.hdf5"

    def clean(self) -> list[Path]:
        """Remove leftovers of an interrupted write (``*.tmp-*``); returns what was removed."""
        if not self.episodes_dir.is_dir():
            return []
        removed = [p for p in self.episodes_dir.iterdir() if TMP_MARK in p.name]
        for p in removed:
            p.unlink()
        return removed

    def finished(self) -> list[int]:
        """Indices of the finished episode files, ascending."""
        if not self.episodes_dir.is_dir():
            return []
        return sorted(
            int(m.group(1)) for p in self.episodes_dir.iterdir() if (m := _EPISODE_RE.match(p.name))
        )

    def next_index(self) -> int:
        """The first episode index without a finished file (episodes are written in order)."""
        done = self.finished()
        if done != list(range(len(done))):
            missing = min(set(range(done[-1] + 1)) - set(done))
            raise DataError(
                f"stage {self.stage}: episode file {self.episode_path(missing).name} is missing "
                f"but later ones exist; the episode folder {str(self.episodes_dir)!r} was edited"
            )
        return len(done)

    def summaries(self) -> list[dict[str, Any]]:
        """Cheap per-episode summaries (labels, start positions, robot time) of the finished files."""
        from r900ssl.data.episodes import EpisodeReader

        out = []
        for k in self.finished():
            path = self.episode_path(k)
            reader = EpisodeReader(path)
            name = reader.names()[0]
            attrs = reader.attrs(name)
            meta = attrs.get("meta") or {}
            if isinstance(meta, str):
                meta = json.loads(meta)
            out.append(
                {
                    "k": k,
                    "path": str(path),
                    "name": name,
                    "success": bool(attrs["success"]),
                    "green_start": np.asarray(attrs.get("green_start", [np.nan] * 3), float).tolist(),
                    "green_start_est": meta.get("green_start_est"),
                    "robot_seconds": float(meta.get("robot_seconds", 0.0)),
                    "n": int(attrs.get("num_samples", 0)),
                    "grasped": bool(meta.get("grasped", False)),
                    "truth_success": meta.get("truth", {}).get("success"),
                    "grasp_xy": meta.get("grasp_xy"),
                    "seed": int(attrs["seed"]),
                }
            )
        return out
