"""Synthetic frames for runs without data: a coloured square on a noisy plate, labelled by where it is.

``square_frames`` makes a labelled set in memory (the k-NN probe's instant source, no simulator);
``SyntheticFrames`` runs such frames through an objective's CPU views as a resumable batch stream, the
frame source of ``python -m r900ssl.pretrain frames.synthetic=true``.

>>> frames, labels = square_frames(18, size=32, grid=3, seed=0)
>>> frames.shape, frames.dtype.name, sorted(set(labels.tolist())) == list(range(9))
((18, 32, 32, 3), 'uint8', True)
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from r900ssl.engine import dist
from r900ssl.errors import ConfigError


def square_frames(
    n: int,
    *,
    size: int = 64,
    grid: int = 3,
    seed: int = 0,
    square: float = 0.14,
    labelled: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """``n`` synthetic frames ``(n, size, size, 3)`` uint8 and their bin labels ``(n,)`` in ``[0, grid**2)``.

    Each frame: a grey plate with per-pixel noise and a random brightness, one square (side ``square`` of
    the frame, random red/green/blue-ish colour) at a uniformly random position inside a random bin.
    Labels cycle through the bins so every bin is equally represented.
    """
    if n < 1 or grid < 1 or size < 8:
        raise ConfigError(
            f"square_frames needs n >= 1, grid >= 1, size >= 8; got n={n}, grid={grid}, size={size}"
        )
    rng = np.random.default_rng(seed)
    side = max(2, round(square * size))
    cell = (size - side) / grid
    labels = np.arange(n) % (grid * grid)
    rng.shuffle(labels)
    base = rng.integers(90, 170, size=(n, 1, 1, 1))
    frames = np.clip(base + rng.normal(0, 12, size=(n, size, size, 3)), 0, 255).astype(np.uint8)
    palette = np.array([[200, 40, 40], [40, 180, 60], [50, 80, 210]])
    for i, label in enumerate(labels):
        row, col = divmod(int(label), grid)
        y = int(row * cell + rng.uniform(0, max(cell - 1, 0)))
        x = int(col * cell + rng.uniform(0, max(cell - 1, 0)))
        colour = palette[rng.integers(len(palette))] + rng.integers(-25, 25, size=3)
        frames[i, y : y + side, x : x + side] = np.clip(colour, 0, 255)
    return frames, (labels if labelled else np.zeros(n, np.int64)).astype(np.int64)


class SyntheticFrames:
    """In-memory frames (coloured squares on a noisy plate) run through the objective's CPU views.

    ``SyntheticFrames(...)(position)`` yields batches from ``position`` on; the view randomness is a
    function of the position, so a resumed run sees the batches an uninterrupted one would.
    """

    def __init__(self, cpu_transform, batch_size: int, *, frames: int, size: int, seed: int):
        self.images, _ = square_frames(frames, size=size, grid=4, seed=seed + 7919 * dist.rank())
        self.cpu_transform = cpu_transform
        self.batch_size = batch_size
        self.seed = seed

    def batch(self, position: int) -> dict[str, Any]:
        rng = np.random.default_rng([self.seed, dist.rank(), position])
        if hasattr(self.cpu_transform, "seed"):
            self.cpu_transform.seed([self.seed, dist.rank(), position])
        idx = rng.integers(0, len(self.images), self.batch_size)
        views = [self.cpu_transform(self.images[i]) for i in idx]
        views = [v if isinstance(v, (tuple, list)) else (v,) for v in views]
        return {"views": [torch.stack([v[j] for v in views]) for j in range(len(views[0]))]}

    def __call__(self, position: int):
        while True:
            yield self.batch(position)
            position += 1
