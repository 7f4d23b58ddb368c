"""Object-tracking service: runs the colour detectors on each frame's camera images and publishes
where the cubes are and the detector's task-state observations (paper Sec. IV-A "object tracking").

The detector is chosen by name (``colour``: the simulator cell's colour detectors,
:mod:`r900ssl.sim.detect`) or by an import path ``package.module:Class`` (a real cell's own
detector). A detector is called with the frame message (``top_rgb``, ``bottom_rgb``, ``proprio``) and
returns JSON-able values::

    {"green_xy": [x, y] | None, "red_xy": [x, y] | None,     # workspace metres (bottom camera)
     "green_in_gripper": bool,                              # the cube tracked in the closed gripper
     "green_on_red": bool}                                  # green stacked on red, released

Tracking is per frame and stateless, so a replayed frame gives the same track.
"""

from __future__ import annotations

import importlib
from typing import Any

from r900ssl.collect.services.protocol import FRAME, TRACK
from r900ssl.collect.services.runtime import ServiceLogic
from r900ssl.errors import ConfigError

_PASS_THROUGH = ("ep", "i", "subtask", "max_steps", "actor_done")


def load_detector(name: str, kwargs: dict | None = None):
    kwargs = dict(kwargs or {})
    if name == "colour":
        from r900ssl.collect.detection import ColourDetector

        return ColourDetector(**kwargs)
    if ":" in name:
        module, _, attr = name.partition(":")
        try:
            return getattr(importlib.import_module(module), attr)(**kwargs)
        except (ImportError, AttributeError) as err:
            raise ConfigError(f"cannot load detector {name!r}: {err}") from None
    raise ConfigError(f"unknown detector {name!r}; choices: colour, or an import path 'package.module:Class'")


class ObjectTrackerLogic(ServiceLogic):
    name = "tracker"
    inputs = (FRAME,)

    def __init__(self, detector: str = "colour", detector_kwargs: dict | None = None):
        self.detector = load_detector(detector, detector_kwargs)

    def handle(self, topic: str, msg: dict[str, Any]):
        found = self.detector(msg)
        track = {k: msg[k] for k in _PASS_THROUGH if k in msg}
        track["proprio"] = msg["proprio"]
        track.update(found)
        return [(TRACK, track)]
