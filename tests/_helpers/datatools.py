"""Small inputs for the data tests: videos made with OpenCV, an image folder, an episode file."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from r900ssl.data.episodes import Episode, EpisodeWriter


def make_video(path: Path, n: int, size=(64, 48), fourcc="mp4v", fps=30.0) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, size)
    assert writer.isOpened()
    for i in range(n):
        img = np.full((size[1], size[0], 3), (i * 9) % 256, np.uint8)
        cv2.putText(img, str(i), (4, size[1] - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (0, 0, 255), 2)
        writer.write(img)
    writer.release()
    return path


def make_image_folder(folder: Path, n: int, size=(50, 40)) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        cv2.imwrite(str(folder / f"img_{i:03d}.png"), np.full((size[1], size[0], 3), 20 * i, np.uint8))
    return folder


def make_episode_file(path: Path, lengths=(6, 4), hw=(32, 32)) -> Path:
    rng = np.random.default_rng(1)
    with EpisodeWriter(path) as w:
        for k, n in enumerate(lengths):
            w.write(
                Episode(
                    name=f"ep_{k:04d}",
                    top_rgb=np.full((n, *hw, 3), 40 * k, np.uint8),
                    bottom_rgb=np.full((n, hw[0] // 2, hw[1] // 2, 3), 200, np.uint8),
                    proprio=rng.standard_normal((n, 5)).astype(np.float32),
                    actions=rng.standard_normal((n, 5)).astype(np.float32),
                    attrs={
                        "success": bool(k),
                        "task": "push",
                        "subtask": "full",
                        "stage": "random",
                        "seed": k,
                    },
                )
            )
    return path


def make_episode(name="ep_0000", n=5, hw=(12, 16), rng=None, bottom=True, **attrs):
    rng = rng or np.random.default_rng(0)
    base = {
        "success": True,
        "task": "stack_two_layer",
        "subtask": "grasp",
        "stage": "S1",
        "seed": 7,
        "green_start": (0.01, -0.02, 0.005),
        "red_start": (-0.03, 0.04, 0.005),
    }
    base.update(attrs)
    return Episode(
        name=name,
        top_rgb=rng.integers(0, 256, (n, *hw, 3), dtype=np.uint8),
        bottom_rgb=rng.integers(0, 256, (n, 8, 10, 3), dtype=np.uint8) if bottom else None,
        proprio=rng.standard_normal((n, 5)).astype(np.float32),
        actions=rng.standard_normal((n, 5)).astype(np.float32),
        flags=rng.integers(0, 2, (n, 3), dtype=np.uint8),
        attrs=base,
    )
