"""Task-area masks for recorded simulator episodes, by replaying their actions.

An episode stores frames, not segmentation. The simulator is deterministic, so resetting it with the
episode's ``seed`` (and, if needed, its ``green_start`` / ``red_start``) and stepping the recorded
actions reproduces the scene; ``render_segmentation`` then gives the mask of cubes and gripper at each
step. The replay is checked against the stored frames: if they differ by more than ``tolerance``
(mean absolute pixel difference), no mask is returned and the reason is reported.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass
class Replay:
    masks: dict[int, np.ndarray]  # step index -> (H, W) bool
    max_frame_diff: float  # worst mean |stored - replayed| over the requested steps (0..255)
    reason: str | None  # why there are no masks (None when there are)


def _attempts(attrs: dict[str, Any]) -> list[dict[str, Any]]:
    seed = attrs.get("seed")
    tries: list[dict[str, Any]] = []
    if seed is not None:
        tries.append({"seed": int(seed), "options": {}})
    starts = {k: tuple(np.asarray(attrs[k], float)[:2]) for k in ("green_start", "red_start") if k in attrs}
    if starts:
        tries.append({"seed": None if seed is None else int(seed), "options": starts})
    return tries


def replay_masks(
    attrs: dict[str, Any],
    actions: np.ndarray,
    frames: np.ndarray,
    steps: Sequence[int],
    camera: str = "top",
    tolerance: float = 3.0,
) -> Replay:
    """Masks at ``steps`` (frame ``t`` is the observation before ``actions[t]``) or a reason for none."""
    from r900ssl.sim import make_env

    task = attrs.get("task")
    if task not in ("stack_two_layer", "stack_extended", "push"):
        return Replay({}, float("nan"), f"episode task {task!r} is not a simulator task")
    tries = _attempts(attrs)
    if not tries:
        return Replay({}, float("nan"), "episode has no seed or start positions to replay")
    wanted = sorted({int(s) for s in steps})
    kwargs: dict[str, Any] = {
        "image_size": int(frames.shape[1]),
        "cameras": (camera,),
        "max_steps": max(1, len(actions) + 1),
    }
    if task == "stack_two_layer" and attrs.get("subtask") in ("grasp", "stack", "full"):
        kwargs["subtask"] = attrs["subtask"]
    best = float("inf")
    for attempt in tries:
        env = make_env(task, **kwargs)
        try:
            obs, _ = env.reset(seed=attempt["seed"], options=attempt["options"] or None)
            masks, worst = {}, 0.0
            for t in range(wanted[-1] + 1):
                if t in wanted:
                    diff = float(
                        np.abs(obs[f"{camera}_rgb"].astype(np.int16) - frames[t].astype(np.int16)).mean()
                    )
                    worst = max(worst, diff)
                    if diff > tolerance:
                        break
                    masks[t] = env.render_segmentation(camera)
                if t < len(actions):
                    obs, *_ = env.step(actions[t])
            else:
                return Replay(masks, worst, None)
            best = min(best, worst)
        finally:
            env.close()
    return Replay(
        {}, best, f"replayed frames differ from the stored ones (mean |diff| {best:.1f} > {tolerance})"
    )
