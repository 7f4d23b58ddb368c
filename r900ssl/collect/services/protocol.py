"""The message protocol of the monitoring services: topics, and the per-episode ordered buffer that
makes every service idempotent and replayable.

Data flow (one hop per topic; every message carries the episode id ``ep`` and frame index ``i``)::

    robot/StreamSource --frame--> tracker --track--> verifier --state--> manager --decision--> robot
    every service --hb--> supervisor;  supervisor --ctl--> services (ping/stop) --pong--> supervisor

Recovery rule: a service's output for frame ``i`` is a pure function of its inputs for frames
``0..i`` of the same episode. A service keeps those inputs in an :class:`EpisodeSequence`; a duplicate
input re-sends the cached output, and a gap holds output back until the missing frames arrive. The
robot keeps every frame of the episode in flight (it must, to write the episode file), so after a
crash, a restart or a lost message it simply replays frames ``0..i``: the restarted service rebuilds
its state from the replay and emits exactly what the first incarnation would have, so the episode in
flight is neither lost nor labelled differently.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from typing import Any

FRAME, TRACK, STATE, DECISION = "frame", "track", "state", "decision"
HEARTBEAT, CONTROL, PONG = "hb", "ctl", "pong"


class EpisodeSequence:
    """Inputs of recent episodes keyed by frame index, processed strictly in frame order.

    ``step(prev_output, item, i) -> output`` is the service's pure per-frame function; ``add`` returns
    the outputs that became computable (new contiguous frames), or the cached output for a duplicate.
    A few recent episodes are kept so that a late message of an earlier episode does not wipe the
    buffer of the one in flight.
    """

    def __init__(self, step: Callable[[Any, Any, int], Any], keep_episodes: int = 4):
        self._step = step
        self._keep = keep_episodes
        self._episodes: OrderedDict[Any, dict] = OrderedDict()

    def _episode(self, ep) -> dict:
        if ep not in self._episodes:
            self._episodes[ep] = {"inputs": {}, "outputs": [], "state": None}
            while len(self._episodes) > self._keep:
                self._episodes.popitem(last=False)
        return self._episodes[ep]

    def add(self, ep, i: int, item) -> list[tuple[int, Any]]:
        e = self._episode(ep)
        outputs: list = e["outputs"]
        if i < len(outputs):  # duplicate (replay): the downstream may have missed it, send it again
            return [(i, outputs[i])]
        e["inputs"][i] = item
        ready = []
        while len(outputs) in e["inputs"]:
            j = len(outputs)
            out = self._step(outputs[-1] if outputs else None, e["inputs"].pop(j), j)
            outputs.append(out)
            ready.append((j, out))
        return ready

    def __len__(self) -> int:
        return len(self._episodes)
