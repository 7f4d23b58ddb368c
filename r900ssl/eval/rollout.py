"""One policy rollout in the simulator, and the success flags it is judged by (R900 Sec. IV-C).

Any :class:`r900ssl.policies.base.Policy` runs here: the rollout keeps the last ``n_obs_steps``
observations (repeating the first one at the episode start, as Diffusion Policy's ``MultiStepWrapper``),
asks the policy for a chunk, executes its ``n_action_steps`` actions, then re-plans.

Metrics per task (from the simulator's latched flags ``grasped``, ``placed``, ``stacked``):

- ``stack_two_layer``: ``grasp`` (green cube grasped), ``stack`` (green stacked on red);
- ``stack_extended``: ``S_grasping`` (red grasped), ``S_one`` (red placed at the centre),
  ``S_two`` (then green stacked on red: the task's success).
"""

from __future__ import annotations

import collections
import importlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from r900ssl.errors import ConfigError

TASK_METRICS: dict[str, dict[str, str]] = {
    # metric name -> the info flag that decides it
    "stack_two_layer": {"grasp": "grasped", "stack": "stacked"},
    "stack_extended": {"S_grasping": "grasped", "S_one": "placed", "S_two": "success"},
}
DEFAULT_ENV_FACTORY = "r900ssl.sim:make_env"


def task_metrics(task: str) -> dict[str, str]:
    if task not in TASK_METRICS:
        raise ConfigError(f"unknown task {task!r} for success evaluation; choices: {', '.join(TASK_METRICS)}")
    return TASK_METRICS[task]


def resolve_factory(path: str) -> Callable[..., Any]:
    """``"package.module:function"`` -> the function (environment factories for workers)."""
    if ":" not in path:
        raise ConfigError(f"env factory {path!r} must be 'module:function', e.g. {DEFAULT_ENV_FACTORY!r}")
    module, _, attr = path.partition(":")
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as err:
        raise ConfigError(f"cannot import env factory {path!r}: {err}") from None


def start_options(start: dict[str, Any]) -> dict[str, Any]:
    """The ``reset(options=...)`` part of a start: explicit cube positions, if given."""
    return {
        k: tuple(float(v) for v in start[k][:2])
        for k in ("green_start", "red_start")
        if start.get(k) is not None
    }


def run_rollout(
    policy, env, task: str, start: dict[str, Any], video_path: str | Path | None = None, camera: str = "top"
) -> dict[str, Any]:
    """Roll ``policy`` out once from ``start`` (``{"seed": int, "green_start"?: (x, y), "red_start"?: (x, y)}``).

    ``camera`` is the camera the policy was trained on (its checkpoint's ``camera``); its frames fill the
    policy's image input (``top_rgb``, the name every head reads its one camera under).

    Returns the start positions the simulator used, the latched flags, ``success``, each task metric
    (bool), the number of steps, and the video path if one was written.
    """
    metrics = task_metrics(task)
    seed = int(start["seed"])
    obs, info = env.reset(seed=seed, options=start_options(start))
    policy.reset(seed=seed)
    n_obs = int(policy.n_obs_steps)
    history: collections.deque = collections.deque([obs] * n_obs, maxlen=n_obs)
    key = f"{camera}_rgb"
    if key not in obs:
        raise ConfigError(f"the environment renders no {camera!r} camera; found {sorted(obs)}")
    frames = [obs[key]] if video_path else None
    steps, done = 0, False
    while not done:
        stacked = {
            "top_rgb": np.stack([o[key] for o in history]),
            "proprio": np.stack([np.asarray(o["proprio"], np.float32) for o in history]),
        }
        chunk = np.asarray(policy.predict_action(stacked), dtype=np.float32).reshape(-1, 5)
        for action in chunk[: int(policy.n_action_steps)]:
            obs, _, terminated, truncated, info = env.step(action)
            history.append(obs)
            steps += 1
            if frames is not None:
                frames.append(obs[key])
            if terminated or truncated:
                done = True
                break
    result = {
        "seed": seed,
        "green_start": [float(v) for v in np.asarray(info["green_start"])[:2]],
        "red_start": [float(v) for v in np.asarray(info["red_start"])[:2]],
        "grasped": bool(info.get("grasped", False)),
        "placed": bool(info.get("placed", False)),
        "stacked": bool(info.get("stacked", False)),
        "success": bool(info.get("success", False)),
        "steps": steps,
    }
    result.update({name: bool(result[flag]) for name, flag in metrics.items()})
    if frames is not None:
        result["video"] = str(write_video(video_path, frames))
    return result


def write_video(path: str | Path, frames: list[np.ndarray], fps: int = 10, min_side: int = 256) -> Path:
    """RGB frames -> mp4 (OpenCV ``mp4v``), upscaled (nearest) so small renders stay viewable."""
    import cv2

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    h, w = frames[0].shape[:2]
    k = max(1, int(np.ceil(min_side / max(h, w))))
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w * k, h * k))
    try:
        for f in frames:
            big = cv2.resize(f, (w * k, h * k), interpolation=cv2.INTER_NEAREST) if k > 1 else f
            writer.write(cv2.cvtColor(np.ascontiguousarray(big), cv2.COLOR_RGB2BGR))
    finally:
        writer.release()
    return path
