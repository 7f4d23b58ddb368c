"""Task-state verification service: turns the tracker's per-frame observations into the task state
(grasped / placed / stacked) by matching pre-defined success patterns (paper Sec. IV-A: "task state
verification against pre-defined success patterns (e.g., object tracked in the closed gripper)").

Patterns (each must hold for ``settle_frames`` consecutive frames before its flag latches, so a
transient detection never labels an episode):

- *grasped*: the green cube is tracked in the closed gripper (the tracker's ``green_in_gripper``) and
  the fingertips are above ``grasp_min_z``, where a cube resting on the plate cannot be between the
  fingers (cube height + finger length below the tip + 3 mm): a gripper hovering half-closed just
  above a resting cube looks "held" to the bottom camera and the finger gap, but is not;
- *stacked*: the green cube is tracked on top of the red cube, released (``green_on_red``);
- *missed grasp* (a failure pattern, not latched): the gripper is closed on nothing (opening below
  ``empty_opening``) and lifted above ``lift_z``.

The state of frame ``i`` is a pure function of the tracks ``0..i`` (:class:`EpisodeSequence`).
"""

from __future__ import annotations

from typing import Any

from r900ssl import spec
from r900ssl.collect.services.protocol import STATE, TRACK, EpisodeSequence
from r900ssl.collect.services.runtime import ServiceLogic
from r900ssl.sim.cell import FINGER_BELOW


class TaskVerifierLogic(ServiceLogic):
    name = "verifier"
    inputs = (TRACK,)

    def __init__(
        self,
        settle_frames: int = spec.SETTLE_STEPS,
        empty_opening: float = 0.05,
        lift_z: float = spec.GRASP_Z + 0.01,
        grasp_min_z: float = spec.CUBE_SIZE + FINGER_BELOW + 0.003,
    ):
        self.grasp_min_z = float(grasp_min_z)
        self.settle_frames = int(settle_frames)
        self.empty_opening = float(empty_opening)
        self.lift_z = float(lift_z)
        self._seq = EpisodeSequence(self._step)

    def _step(self, prev: dict | None, track: dict[str, Any], i: int) -> dict[str, Any]:
        prev = prev or {
            "grasped": False,
            "placed": False,
            "stacked": False,
            "streak": {"grasped": 0, "placed": 0, "stacked": 0},
        }
        streak = dict(prev["streak"])
        now = {
            "grasped": bool(track.get("green_in_gripper"))
            and i > 0
            and float(track["proprio"][2]) >= self.grasp_min_z,
            "placed": bool(track.get("placed")) and i > 0,
            "stacked": bool(track.get("green_on_red")) and i > 0,
        }
        flags = {}
        for key, value in now.items():
            streak[key] = streak[key] + 1 if value else 0
            flags[key] = prev[key] or streak[key] >= self.settle_frames
        prop = track["proprio"]
        missed = float(prop[4]) < self.empty_opening and float(prop[2]) >= self.lift_z
        subtask = track.get("subtask", "full")
        success = flags["grasped"] if subtask == "grasp" else flags["stacked"]
        return {
            "ep": track["ep"],
            "i": i,
            **flags,
            "streak": streak,
            "success": bool(success),
            "missed_grasp": bool(missed and not now["grasped"]),
            "actor_done": bool(track.get("actor_done")),
            "max_steps": int(track["max_steps"]),
            "subtask": subtask,
            "track": {k: track.get(k) for k in ("green_xy", "red_xy", "green_in_gripper", "green_on_red")},
        }

    def handle(self, topic: str, msg: dict[str, Any]):
        return [(STATE, out) for _, out in self._seq.add(msg["ep"], int(msg["i"]), msg)]
