"""Drawing saliency: heat-map overlays, PNG grids (frame / overlay / task mask per column), mp4 videos.

The colour map is cividis (dark blue to yellow): perceptually uniform and free of the red and green of
the cubes, so a hot spot is never mistaken for a cube.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from r900ssl.errors import DataError

COLORMAP = "cividis"


def overlay(frame: np.ndarray, saliency: np.ndarray, alpha: float = 0.5) -> np.ndarray:
    """RGB uint8 frame (H, W, 3) blended with the cividis colour map of a [0, 1] saliency map (H, W)."""
    if frame.shape[:2] != saliency.shape:
        raise DataError(f"frame {frame.shape[:2]} and saliency {saliency.shape} differ in size")
    heat = cv2.applyColorMap(np.uint8(255 * np.clip(saliency, 0, 1)), cv2.COLORMAP_CIVIDIS)
    heat = cv2.cvtColor(heat, cv2.COLOR_BGR2RGB)
    return np.uint8(np.clip((1 - alpha) * frame.astype(np.float32) + alpha * heat, 0, 255))


def mask_image(frame: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """The frame darkened outside the task-area mask (so the mask's extent is visible)."""
    out = frame.astype(np.float32) * 0.25
    out[mask] = frame[mask]
    return np.uint8(out)


ROW_TITLES = ("frame", "saliency over the frame", "task area: cubes + gripper")


def grid(
    frames: Sequence[np.ndarray],
    maps: Sequence[np.ndarray],
    masks: Sequence[np.ndarray | None],
    labels: Sequence[str],
    min_side: int = 160,
    alpha: float = 0.5,
) -> np.ndarray:
    """RGB uint8 image: one column per frame (titled by ``labels``), rows for the frame, its saliency
    overlay and (when known) the frame darkened outside the task mask, each row named on the left, and a
    colour bar of the normalised saliency. ``min_side`` is a cell's side in pixels, at least."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    if not (len(frames) == len(maps) == len(masks) == len(labels)) or not frames:
        raise DataError(f"saliency grid needs as many frames, maps, masks and labels, at least one; found "
                        f"{len(frames)}, {len(maps)}, {len(masks)}, {len(labels)}")
    depth = 3 if any(m is not None for m in masks) else 2
    dpi = 100
    cell = max(min_side, 64) / dpi
    fig, axes = plt.subplots(depth, len(frames), figsize=(cell * len(frames) + 1.6, cell * depth + 0.5),
                             dpi=dpi, squeeze=False, layout="constrained")  # fmt: skip
    for j, (frame, sal, mask, label) in enumerate(zip(frames, maps, masks, labels, strict=True)):
        cells = [frame, overlay(frame, sal, alpha), mask_image(frame, mask) if mask is not None else None]
        for i in range(depth):
            ax = axes[i, j]
            ax.set_xticks([]), ax.set_yticks([])
            if cells[i] is None:
                ax.text(0.5, 0.5, "no mask", ha="center", va="center", fontsize=8, transform=ax.transAxes)
            else:
                ax.imshow(cells[i], interpolation="nearest")
            if i == 0:
                ax.set_title(label, fontsize=8)
            if j == 0:
                ax.set_ylabel(ROW_TITLES[i], fontsize=8)
    bar = fig.colorbar(ScalarMappable(Normalize(0, 1), cmap=COLORMAP), ax=axes[1, :].tolist(), shrink=0.9)
    bar.set_label("saliency (normalised)", fontsize=8)
    bar.ax.tick_params(labelsize=7)
    fig.canvas.draw()
    image = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return image


def write_png(path: str | os.PathLike, rgb: np.ndarray) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise DataError(f"cannot write image {str(path)!r}")
    return path


def write_mp4(path: str | os.PathLike, frames: Sequence[np.ndarray], fps: int = 10) -> Path:
    """Write RGB uint8 frames as an mp4 (OpenCV's ``mp4v`` codec)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not frames:
        raise DataError("no frames to write to the saliency video")
    h, w = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (w, h))
    if not writer.isOpened():
        raise DataError(f"cannot open video writer for {str(path)!r}")
    try:
        for f in frames:
            writer.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    finally:
        writer.release()
    return path
