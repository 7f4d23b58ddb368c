"""Drawing saliency: heat-map overlays, PNG grids (frame / overlay / task mask per column), mp4 videos."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from r900ssl.errors import DataError


def overlay(frame: np.ndarray, saliency: np.ndarray, alpha: float = 0.5) -> np.ndarray:
    """RGB uint8 frame (H, W, 3) blended with the JET colour map of a [0, 1] saliency map (H, W)."""
    if frame.shape[:2] != saliency.shape:
        raise DataError(f"frame {frame.shape[:2]} and saliency {saliency.shape} differ in size")
    heat = cv2.applyColorMap(np.uint8(255 * np.clip(saliency, 0, 1)), cv2.COLORMAP_JET)
    heat = cv2.cvtColor(heat, cv2.COLOR_BGR2RGB)
    return np.uint8(np.clip((1 - alpha) * frame.astype(np.float32) + alpha * heat, 0, 255))


def mask_image(frame: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """The frame darkened outside the task-area mask (so the mask's extent is visible)."""
    out = frame.astype(np.float32) * 0.25
    out[mask] = frame[mask]
    return np.uint8(out)


def _label(img: np.ndarray, text: str) -> np.ndarray:
    scale = max(0.3, img.shape[1] / 400)
    out = img.copy()
    cv2.putText(
        out, text, (3, int(16 * scale) + 4), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1, cv2.LINE_AA
    )
    return out


def _upscale(img: np.ndarray, scale: int) -> np.ndarray:
    return cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)


def grid(
    frames: Sequence[np.ndarray],
    maps: Sequence[np.ndarray],
    masks: Sequence[np.ndarray | None],
    labels: Sequence[str],
    min_side: int = 160,
    alpha: float = 0.5,
) -> np.ndarray:
    """One column per frame: the frame, its saliency overlay, and (when known) the task mask."""
    cols = []
    for frame, sal, mask, label in zip(frames, maps, masks, labels):
        scale = max(1, int(np.ceil(min_side / frame.shape[0])))
        rows = [_label(_upscale(frame, scale), label), _upscale(overlay(frame, sal, alpha), scale)]
        if mask is not None:
            rows.append(_upscale(mask_image(frame, mask), scale))
        cols.append(rows)
    depth = max(len(c) for c in cols)
    side = cols[0][0].shape[0]
    for c in cols:  # a column without a mask gets a black cell so the grid stays rectangular
        c += [np.zeros_like(c[0])] * (depth - len(c))
    sep = 2
    h = depth * side + (depth - 1) * sep
    w = sum(c[0].shape[1] for c in cols) + (len(cols) - 1) * sep
    canvas = np.full((h, w, 3), 255, np.uint8)
    x = 0
    for c in cols:
        for r, cell in enumerate(c):
            canvas[r * (side + sep) : r * (side + sep) + side, x : x + cell.shape[1]] = cell
        x += c[0].shape[1] + sep
    return canvas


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
