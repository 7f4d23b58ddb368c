"""The tracker service's detector for the simulated cell: the colour detectors of
:mod:`r900ssl.sim.detect`, which read only the bottom and top frames, the proprioception and the
cameras' calibration, never the simulator's object state.

Per frame (stateless, so replays give identical answers) it reports where the cubes are on the plate
(bottom camera) and the detector's instantaneous task-state decisions; the verifier service latches
them over frames (``SuccessDetector``'s latching, moved into the verifier so that it can be rebuilt from
a replay).
"""

from __future__ import annotations

from typing import Any

import numpy as np


class ColourDetector:
    """``detector(frame_msg) -> {green_xy, red_xy, green_in_gripper, green_on_red, placed}``."""

    def __init__(self, task: str = "stack_two_layer", max_gap: float | None = None):
        self.task = task
        self.max_gap = max_gap
        self._detectors: dict[int, Any] = {}

    def _detector(self, image_size: int):
        if image_size not in self._detectors:
            from r900ssl.sim.cell import CellConfig
            from r900ssl.sim.detect import SuccessDetector

            gap = self.max_gap if self.max_gap is not None else CellConfig().gripper_max_gap
            self._detectors[image_size] = SuccessDetector(self.task, image_size=image_size, max_gap=gap)
        return self._detectors[image_size]

    def __call__(self, msg: dict[str, Any]) -> dict[str, Any]:
        bottom = np.asarray(msg["bottom_rgb"])
        top = msg.get("top_rgb")
        det = self._detector(int(bottom.shape[0]))
        st = det.tracker.update(bottom, None if top is None else np.asarray(top), msg["proprio"])
        xy = {
            c: (None if st.cubes[c].plate_xy is None else [float(v) for v in st.cubes[c].plate_xy])
            for c in ("green", "red")
        }
        return {
            "green_xy": xy["green"],
            "red_xy": xy["red"],
            "green_in_gripper": bool(det.grasped_now(st)),
            "green_on_red": bool(det.stacked_now(st)),
            "placed": bool(det.placed_now(st)) if self.task == "stack_extended" else False,
        }
