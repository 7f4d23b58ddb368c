"""Episode-management service: decides, frame by frame, whether an episode goes on, and with which
label it ends (paper Sec. IV-A: "episode labeling, termination, and resetting").

It consumes the verifier's ``state`` messages (task state of frame ``i`` judged from the cameras and
joints) and publishes a ``decision`` for each frame: ``terminate`` (then the robot resets the cell for
the next episode) or continue, with the labels. Rules, in order:

1. success: the subtask's success pattern has held for ``confirm_frames`` consecutive frames;
2. failure pattern: the gripper has been closed on nothing and lifted for ``fail_frames`` frames (a
   missed grasp; ending it early saves robot time), unless ``fail_fast`` is off;
3. the actor has finished its script (random actions) -> label = current success pattern;
4. the step budget ``max_steps`` is used up -> label = current success pattern.

The decision for frame ``i`` is a pure function of the states ``0..i`` (:class:`EpisodeSequence`), so
a restarted manager re-derives the same decisions from a replay.
"""

from __future__ import annotations

from typing import Any

from r900ssl.collect.services.protocol import DECISION, STATE, EpisodeSequence
from r900ssl.collect.services.runtime import ServiceLogic


class EpisodeManagerLogic(ServiceLogic):
    name = "manager"
    inputs = (STATE,)

    def __init__(self, confirm_frames: int = 2, fail_frames: int = 3, fail_fast: bool = True):
        self.confirm_frames = int(confirm_frames)
        self.fail_frames = int(fail_frames)
        self.fail_fast = bool(fail_fast)
        self._seq = EpisodeSequence(self._step)

    def _step(self, prev: dict | None, state: dict[str, Any], i: int) -> dict[str, Any]:
        prev = prev or {"success_streak": 0, "fail_streak": 0}
        success_now = bool(state["success"])
        success_streak = prev["success_streak"] + 1 if success_now else 0
        fail_streak = prev["fail_streak"] + 1 if state.get("missed_grasp") else 0
        reason = None
        if success_streak >= self.confirm_frames:
            reason = "success pattern held"
        elif self.fail_fast and fail_streak >= self.fail_frames:
            reason = "missed grasp"
        elif state.get("actor_done"):
            reason = "actor finished"
        elif i + 1 >= int(state["max_steps"]):
            reason = "step budget used"
        return {
            "ep": state["ep"],
            "i": i,
            "terminate": reason is not None,
            "success": success_now if reason is not None else False,
            "reason": reason or "",
            "grasped": bool(state["grasped"]),
            "placed": bool(state["placed"]),
            "stacked": bool(state["stacked"]),
            "track": state.get("track", {}),
            "success_streak": success_streak,
            "fail_streak": fail_streak,
        }

    def handle(self, topic: str, msg: dict[str, Any]):
        return [(DECISION, out) for _, out in self._seq.add(msg["ep"], int(msg["i"]), msg)]
