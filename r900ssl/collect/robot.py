"""The robot side of collection: a camera + joint stream source, and the loop that runs one episode
through the monitoring services.

:class:`StreamSource` is what a cell must provide: ``reset`` to a new start and ``step`` with an
absolute target, each returning the observation (``top_rgb``, ``bottom_rgb``, ``proprio``) and a dict
of ground truth (empty on a real robot). :class:`SimStreamSource` is the built-in simulator; a real arm
implements the same three methods around its camera drivers and position controller.

:class:`EpisodeRunner` executes an actor in lock-step with the services: it publishes frame ``i``,
waits for the episode manager's decision on frame ``i`` (continue or terminate, with the labels), and
only then executes the action, as the real arm does while the services watch. It keeps every frame
of the episode in flight and replays frames ``0..i`` whenever a decision is late (a crashed, stalled
or restarting service, or a lost message), so the episode survives any service failure unchanged.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from r900ssl.collect.services.protocol import DECISION, FRAME
from r900ssl.errors import R900Error
from r900ssl.io import to_plain


class StreamSource(ABC):
    """Camera and joint streams of one cell."""

    @abstractmethod
    def reset(self, seed: int, options: dict | None = None) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Put the cell in a new start state; -> (observation, ground truth)."""

    @abstractmethod
    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Execute one 10 Hz absolute target; -> (observation, ground truth)."""

    def close(self) -> None:
        pass

    @property
    def env(self):
        """The simulator (scripted actors read true poses from it); ``None`` on a real robot."""
        return None


class SimStreamSource(StreamSource):
    """The simulated cell (``r900ssl/StackTwoLayer-v0``) as a stream source."""

    def __init__(
        self,
        task: str = "stack_two_layer",
        subtask: str = "full",
        image_size: int = 64,
        cameras=("top", "bottom"),
        max_steps: int | None = None,
        offsamples: int = 0,
    ):
        from r900ssl.sim import make_env  # loads triton before the first EGL context (r900ssl.sim.gl)

        self._env = make_env(
            task,
            subtask=subtask,
            image_size=image_size,
            cameras=tuple(cameras),
            max_steps=max_steps,
            offsamples=offsamples,
        )

    @property
    def env(self):
        return self._env

    def reset(self, seed: int, options: dict | None = None):
        return self._env.reset(seed=int(seed), options=options)

    def step(self, action):
        obs, _, _, _, info = self._env.step(action)
        return obs, info

    def close(self) -> None:
        self._env.close()


@dataclass
class RecordedEpisode:
    """What one episode produced: arrays, the services' labels and the simulator's ground truth."""

    top_rgb: np.ndarray
    bottom_rgb: np.ndarray
    proprio: np.ndarray
    actions: np.ndarray
    flags: np.ndarray  # (n, 3) uint8 from the services (cameras + joints): grasped, placed, stacked
    success: bool  # the services' label
    reason: str  # why the manager ended the episode
    truth: list[dict[str, Any]] = field(default_factory=list)  # per-frame simulator info (checking only)
    tracks: list[dict[str, Any]] = field(default_factory=list)  # per-frame tracker output
    replays: int = 0  # how often frames had to be re-sent

    def __len__(self) -> int:
        return len(self.actions)


_TRUTH_KEYS = ("grasped", "placed", "stacked", "success", "holding", "green_start", "red_start")


def _plain_truth(info: dict[str, Any]) -> dict[str, Any]:
    return to_plain({k: info[k] for k in _TRUTH_KEYS if k in info})


class EpisodeRunner:
    """Runs episodes through the services on ``transport`` (the supervisor's client connection)."""

    def __init__(
        self,
        transport,
        supervisor=None,
        ack_timeout_s: float = 0.5,
        episode_timeout_s: float = 120.0,
        on_frame=None,
    ):
        self.pub = transport.publisher()
        self.sub = transport.subscriber([DECISION])
        self.supervisor = supervisor
        self.ack_timeout_s = float(ack_timeout_s)
        self.episode_timeout_s = float(episode_timeout_s)
        self.on_frame = on_frame  # test hook: called as on_frame(ep, i) after frame i is published

    def close(self) -> None:
        self.sub.close()
        self.pub.close()

    def _frame_msg(
        self, ep, i: int, obs: dict, subtask: str, max_steps: int, done: bool, replay: bool
    ) -> dict:
        msg = {
            "ep": ep,
            "i": i,
            "subtask": subtask,
            "max_steps": int(max_steps),
            "actor_done": bool(done),
            "replay": replay,
            "proprio": np.asarray(obs["proprio"], np.float32),
        }
        for cam in ("top_rgb", "bottom_rgb"):
            if cam in obs:
                msg[cam] = obs[cam]
        return msg

    def _await_decision(self, ep, i: int, sent: list[dict]) -> dict:
        start = time.monotonic()
        next_replay = start + self.ack_timeout_s
        replays = 0
        while True:
            item = self.sub.recv(timeout_s=0.02)
            if item is not None and item[1].get("ep") == ep and item[1].get("i") == i:
                return {**item[1], "_replays": replays}
            now = time.monotonic()
            if self.supervisor is not None:
                self.supervisor.check()
            if now - start > self.episode_timeout_s:
                raise R900Error(
                    f"no decision for frame {i} of episode {ep!r} within {self.episode_timeout_s:.0f} s; "
                    "are the monitoring services running?"
                )
            if now >= next_replay:
                for msg in sent[: i + 1]:  # rebuild any service's state from the start of the episode
                    self.pub.send(FRAME, {**msg, "replay": True})
                replays += 1
                next_replay = now + self.ack_timeout_s

    def run(
        self,
        ep,
        source: StreamSource,
        actor,
        seed: int,
        subtask: str,
        max_steps: int,
        options: dict | None = None,
    ) -> RecordedEpisode:
        obs, info = source.reset(seed, options)
        actor.reset(source.env)
        frames: list[dict] = []
        sent: list[dict] = []
        actions, flags, truth, tracks = [], [], [], []
        replays = 0
        i = 0
        while True:
            action = np.asarray(actor.act(obs, info), np.float32)
            done = bool(getattr(actor, "done", False))
            msg = self._frame_msg(ep, i, obs, subtask, max_steps, done, replay=False)
            frames.append(obs)
            sent.append(msg)
            actions.append(action)
            truth.append(_plain_truth(info))
            self.pub.send(FRAME, msg)
            if self.on_frame is not None:
                self.on_frame(ep, i)
            decision = self._await_decision(ep, i, sent)
            replays += decision.pop("_replays")
            flags.append([int(decision["grasped"]), int(decision["placed"]), int(decision["stacked"])])
            tracks.append(decision.get("track", {}))
            if decision["terminate"]:
                break
            obs, info = source.step(action)
            i += 1
        stack = lambda key: np.stack([f[key] for f in frames]) if key in frames[0] else None
        return RecordedEpisode(
            top_rgb=stack("top_rgb"),
            bottom_rgb=stack("bottom_rgb"),
            proprio=np.stack([np.asarray(f["proprio"], np.float32) for f in frames]),
            actions=np.stack(actions),
            flags=np.asarray(flags, np.uint8).reshape(-1, 3),
            success=bool(decision["success"]),
            reason=str(decision["reason"]),
            truth=truth,
            tracks=tracks,
            replays=replays,
        )
