"""Did pre-training learn anything? k-NN accuracy of a frozen encoder on frames with known labels.

The label is *where the cube is*: the workspace is cut into ``grid x grid`` bins and a frame's label is
the bin holding the object. A policy head on a frozen encoder (R900 Sec. IV-C) needs exactly this
information, so an encoder whose features separate the bins better than a randomly initialised one's
has learned something useful from the random-exploration frames.

Two labelled frame sets:

* ``square_frames`` (:mod:`r900ssl.data.synthetic`): a coloured square on a noisy plate (no simulator,
  instant);
* ``sim_frames``: top-camera renders of ``r900ssl/StackTwoLayer-v0`` with the green cube placed at a
  known position in each bin (MuJoCo; slower).

The classifier is DINO's weighted k-NN (Caron et al. 2021, ``eval_knn.py``; after Wu et al. 2018):
cosine similarity of L2-normalised features, the ``k`` nearest training frames vote with weight
``exp(sim / T)``.

>>> import torch
>>> from r900ssl.encoders import build_encoder
>>> train, test = square_frames(90, seed=0), square_frames(45, seed=1)
>>> acc = knn_accuracy(build_encoder("resnet_tiny"), *train, *test, k=5)
>>> 0.0 <= acc <= 1.0
True
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
import torch.nn.functional as F

from r900ssl.data.synthetic import square_frames
from r900ssl.errors import ConfigError, DataError


def _bin_centres(grid: int, low: float, high: float) -> np.ndarray:
    edges = np.linspace(low, high, grid + 1)
    return (edges[:-1] + edges[1:]) / 2


def sim_frames(
    n: int,
    *,
    env_id: str = "r900ssl/StackTwoLayer-v0",
    image_size: int = 64,
    grid: int = 3,
    seed: int = 0,
    camera: str = "top",
) -> tuple[np.ndarray, np.ndarray]:
    """``n`` top-camera frames of the simulated cell with the green cube in a known bin, and the bins.

    Bins tile the green cube's start area (the workspace minus the wall margin); within a bin the cube
    is placed uniformly at random, the red cube where the environment's reset puts it.
    """
    import gymnasium as gym

    import r900ssl.sim  # noqa: F401  (registers the environments)
    from r900ssl import spec

    rng = np.random.default_rng(seed)
    half = spec.WORKSPACE_HALF - spec.WALL_MARGIN
    edges = np.linspace(-half, half, grid + 1)
    env = gym.make(env_id, image_size=image_size, cameras=(camera,))
    frames, labels = [], []
    try:
        for i in range(n):
            label = i % (grid * grid)
            row, col = divmod(label, grid)
            x = rng.uniform(edges[col], edges[col + 1])
            y = rng.uniform(edges[row], edges[row + 1])
            obs, _ = env.reset(seed=int(seed * 100_003 + i), options={"green_start": (float(x), float(y))})
            frames.append(obs[f"{camera}_rgb"])
            labels.append(label)
    finally:
        env.close()
    if not frames:
        raise DataError(f"{env_id} produced no frames for {n} requested")
    return np.stack(frames), np.asarray(labels, np.int64)


@torch.no_grad()
def calibrate_batchnorm(
    encoder: torch.nn.Module, images: np.ndarray, batch_size: int = 64
) -> torch.nn.Module:
    """Re-estimate BatchNorm running statistics on ``images`` (cumulative average), then eval mode.

    A random ResNet's BatchNorm statistics (mean 0, variance 1) do not match any real frames, which alone
    makes its features look worse than they are; calibrating them gives pre-training a fair baseline.
    No-op for encoders without BatchNorm (ViTs). Returns the encoder.
    """
    norms = [m for m in encoder.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)]
    if not norms:
        return encoder
    saved = [m.momentum for m in norms]
    for m in norms:
        m.reset_running_stats()
        m.momentum = None
    encoder.train()
    images = torch.as_tensor(images)
    for i in range(0, len(images), batch_size):
        encoder(encoder.preprocess(images[i : i + batch_size]))
    for m, momentum in zip(norms, saved):
        m.momentum = momentum
    return encoder.eval()


@torch.no_grad()
def extract_features(
    encoder: torch.nn.Module, images: np.ndarray | torch.Tensor, batch_size: int = 64
) -> torch.Tensor:
    """L2-normalised features ``(n, D)`` of uint8 frames, encoder in eval mode (its mode is restored)."""
    was_training = encoder.training
    encoder.eval()
    try:
        images = torch.as_tensor(images)
        out = [
            encoder(encoder.preprocess(images[i : i + batch_size])).float()
            for i in range(0, len(images), batch_size)
        ]
    finally:
        encoder.train(was_training)
    return F.normalize(torch.cat(out).cpu(), dim=1)


def knn_predict(
    train_features: torch.Tensor,
    train_labels: torch.Tensor,
    test_features: torch.Tensor,
    *,
    k: int = 20,
    temperature: float = 0.07,
    num_classes: int | None = None,
) -> torch.Tensor:
    """Weighted k-NN labels of ``test_features`` (DINO ``knn_classifier``): votes ``exp(cos / T)``.

    Features must be L2-normalised. Pure function.
    """
    if len(train_features) == 0:
        raise DataError("k-NN needs at least one training frame")
    k = min(int(k), len(train_features))
    num_classes = int(num_classes or int(train_labels.max()) + 1)
    sims = test_features @ train_features.T  # (n_test, n_train)
    top, idx = sims.topk(k, dim=1)
    weights = (top / temperature).exp()
    votes = torch.zeros(len(test_features), num_classes, dtype=weights.dtype)
    votes.scatter_add_(1, train_labels[idx], weights)
    return votes.argmax(dim=1)


def knn_accuracy(
    encoder: torch.nn.Module,
    train_images: np.ndarray,
    train_labels: np.ndarray | Sequence[int],
    test_images: np.ndarray,
    test_labels: np.ndarray | Sequence[int],
    *,
    k: int = 20,
    temperature: float = 0.07,
) -> float:
    """Fraction of ``test_images`` whose k-NN label (over ``train_images``' features) is right."""
    train_y = torch.as_tensor(np.asarray(train_labels), dtype=torch.long)
    test_y = torch.as_tensor(np.asarray(test_labels), dtype=torch.long)
    pred = knn_predict(
        extract_features(encoder, train_images),
        train_y,
        extract_features(encoder, test_images),
        k=k,
        temperature=temperature,
        num_classes=int(max(train_y.max(), test_y.max())) + 1,
    )
    return float((pred == test_y).float().mean())


def labelled_frames(
    source: str, n: int, *, image_size: int, grid: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """``square_frames`` or ``sim_frames`` by name (the ``knn.source`` option of ``r900ssl.pretrain``)."""
    if source == "squares":
        return square_frames(n, size=image_size, grid=grid, seed=seed)
    if source == "sim":
        return sim_frames(n, image_size=image_size, grid=grid, seed=seed)
    raise ConfigError(f"unknown k-NN frame source {source!r}; choices: sim, squares")
