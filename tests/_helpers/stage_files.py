"""Episode files laid out as the collector stores them, without the simulator."""

import numpy as np

from r900ssl.collect.store import StageStore
from r900ssl.data.episodes import Episode, EpisodeWriter


def fake_stage_episode(run_dir, stage, k, xy, success):
    """A tiny episode file as the collector writes it (for composition tests: no simulator)."""
    n = 3
    ep = Episode(
        name=f"{stage}_{k:06d}",
        top_rgb=np.zeros((n, 4, 4, 3), np.uint8),
        proprio=np.zeros((n, 5), np.float32),
        actions=np.zeros((n, 5), np.float32),
        attrs={
            "success": success,
            "task": "stack_two_layer",
            "subtask": "grasp",
            "stage": stage,
            "seed": k,
            "green_start": np.array([*xy, 0.005]),
            "red_start": np.zeros(3),
            "meta": {"green_start_est": list(xy), "robot_seconds": 55.0, "truth": {"success": success}},
        },
    )
    path = StageStore(run_dir, stage).episode_path(k)
    path.parent.mkdir(parents=True, exist_ok=True)
    with EpisodeWriter(path) as w:
        w.write(ep)
