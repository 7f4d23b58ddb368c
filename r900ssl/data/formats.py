"""Episode sources in other layouts: a LeRobot dataset folder or a robomimic HDF5 file, through a key map.

The key map says which stored keys play the roles the policies need::

    top      the camera the policy sees       LeRobot: observation.images.<name>   robomimic: agentview_image
    proprio  state columns, concatenated       LeRobot: [observation.state]         robomimic: [robot0_eef_pos, ...]
    actions  the action column                 LeRobot: action                      robomimic: actions

``null`` entries take the defaults above (robomimic also ``top_rgb`` and ``proprio``, the keys of
r900ssl's robomimic export). ``format=auto`` picks ``lerobot`` for a folder with ``meta/info.json``,
``robomimic`` for an HDF5 file with a ``mask`` group, ``r900`` for r900ssl episode files (``obs/top_rgb``
+ ``obs/proprio``) and ``robomimic`` for any other HDF5 file.

>>> read_episodes("my_lerobot_dataset", "auto", {"top": "observation.images.front"})   # doctest: +SKIP
[ForeignEpisode(name='episode_000000', ...), ...]
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from r900ssl.errors import ConfigError, DataError, unknown_choice

FORMATS = ("auto", "r900", "lerobot", "robomimic")
KEY_ROLES = ("top", "proprio", "actions")
# robomimic's usual end-effector proprio (robosuite observation names), used when present.
ROBOMIMIC_PROPRIO = ("robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos")


@dataclass
class ForeignEpisode:
    """Low-dim arrays of one episode of a LeRobot / robomimic source, and how to read its frames."""

    path: str
    name: str
    proprio: np.ndarray
    actions: np.ndarray
    attrs: dict[str, Any] = field(default_factory=dict)
    source: dict[str, Any] = field(default_factory=dict)  # {"format", "top", "index"}: see load_frames


def normalize_keys(keys: Mapping[str, Any] | None) -> dict[str, Any]:
    keys = dict(keys or {})
    for k in keys:
        if k not in KEY_ROLES:
            raise unknown_choice("data key role", k, KEY_ROLES)
    proprio = keys.get("proprio")
    if isinstance(proprio, str):
        proprio = [proprio]
    return {"top": keys.get("top"), "proprio": list(proprio) if proprio else None, "actions": keys.get("actions")}


def detect_format(path: str | os.PathLike) -> str:
    """``lerobot`` | ``r900`` | ``robomimic`` for one path (see the module docstring)."""
    from r900ssl.data.lerobot import is_lerobot_dataset

    p = Path(path)
    if p.is_dir():
        if is_lerobot_dataset(p):
            return "lerobot"
        files = sorted(q for q in p.iterdir() if q.suffix in (".hdf5", ".h5") and q.is_file())
        return detect_format(files[0]) if files else "r900"
    if p.is_file() and p.suffix in (".hdf5", ".h5"):
        try:
            with h5py.File(p, "r") as f:
                data = f.get("data")
                if data is None or not len(data):
                    return "r900"
                first = data[min(data.keys())]
                if "mask" in f:  # a split only robomimic files carry (also r900ssl's robomimic export)
                    return "robomimic"
                if "obs" in first and "top_rgb" in first["obs"] and "proprio" in first["obs"]:
                    return "r900"
                return "robomimic"
        except OSError:
            return "r900"  # the r900 reader reports the unreadable file
    return "r900"


def resolve_format(source: Any, fmt: str = "auto") -> str:
    if fmt not in FORMATS:
        raise unknown_choice("data format", fmt, FORMATS)
    if fmt != "auto":
        return fmt
    items = [source] if isinstance(source, (str, os.PathLike)) else list(source)
    found = {detect_format(i) for i in items}
    if len(found) > 1:
        raise ConfigError(f"data sources mix formats {sorted(found)}; give one format per run (data.format=...)")
    return found.pop() if found else "r900"


def _paths(source: Any) -> list[str]:
    items = [source] if isinstance(source, (str, os.PathLike)) else list(source)
    if not items:
        raise DataError("the episode source is empty; expected a LeRobot folder or a robomimic file")
    for i in items:
        if not Path(i).exists():
            raise DataError(f"episode path {str(i)!r} does not exist")
    return [str(i) for i in items]


def _lerobot_camera(ds, top: str | None) -> str:
    cams = ds.camera_keys
    if top is None:
        if not cams:
            raise DataError(f"LeRobot dataset {str(ds.root)!r} has no camera (video or image) feature")
        return cams[0]
    if top not in cams:
        raise unknown_choice("LeRobot camera (data.keys.top)", top, cams)
    return top


def _robomimic_camera(f, top: str | None) -> str:
    cams = f.image_keys()
    if top is None:
        for name in ("agentview_image", "top_rgb"):  # robosuite's front camera; r900ssl's export
            if name in cams:
                return name
        if not cams:
            raise DataError(f"robomimic file {f.path!r} holds no (n, H, W, 3) uint8 image obs")
        return cams[0]
    if top not in f.obs_keys():
        raise unknown_choice("robomimic image key (data.keys.top)", top, cams)
    return top


def read_episodes(source: str | os.PathLike | Iterable[str | os.PathLike], fmt: str,
                  keys: Mapping[str, Any] | None = None) -> list[ForeignEpisode]:
    """Every episode of the LeRobot folders / robomimic files in ``source`` (low-dim only, no frames)."""
    fmt = resolve_format(source, fmt)
    if fmt not in ("lerobot", "robomimic"):
        raise ConfigError(f"read_episodes reads lerobot or robomimic sources; found format {fmt!r}")
    k = normalize_keys(keys)
    out: list[ForeignEpisode] = []
    for path in _paths(source):
        out.extend(_read_lerobot(path, k) if fmt == "lerobot" else _read_robomimic(path, k))
    return out


def _read_lerobot(path: str, k: dict[str, Any]) -> list[ForeignEpisode]:
    from r900ssl.data.lerobot import LeRobotFolder

    ds = LeRobotFolder(path)
    top = _lerobot_camera(ds, k["top"])
    proprio_keys = k["proprio"] or ["observation.state"]
    action_key = k["actions"] or "action"
    out = []
    for e, meta in enumerate(ds.episodes):
        table = ds.rows(e)
        cols = {}
        for key in [*proprio_keys, action_key]:
            if key not in table.column_names:
                choices = [c for c in table.column_names if c not in ds.camera_keys]
                raise unknown_choice(f"LeRobot column of {path!r}", key, choices)
            cols[key] = _as_2d(ds.column(e, key))
        out.append(ForeignEpisode(
            path=path, name=meta.name,
            proprio=np.concatenate([cols[c] for c in proprio_keys], axis=1),
            actions=cols[action_key],
            # a foreign episode is a demonstration; r900ssl's own export carries its labels (success, stage, ...)
            attrs={"success": True, "tasks": list(meta.tasks), "episode_index": meta.index, **meta.labels},
            source={"format": "lerobot", "top": top, "index": e}))
    return out


def _read_robomimic(path: str, k: dict[str, Any]) -> list[ForeignEpisode]:
    from r900ssl.data.robomimic import RobomimicFile

    f = RobomimicFile(path)
    try:
        top = _robomimic_camera(f, k["top"])
        proprio_keys = k["proprio"] or [key for key in ROBOMIMIC_PROPRIO if key in f.obs_keys()] or (
            ["proprio"] if "proprio" in f.obs_keys() else [])
        if not proprio_keys:
            raise ConfigError(
                f"robomimic file {path!r}: set data.keys.proprio to some of {', '.join(f.low_dim_keys())}"
            )
        action_key = k["actions"] or "actions"
        out = []
        for demo in f.demos:
            attrs: dict[str, Any] = {"success": True, **f.labels(demo)}
            if demo in f.split_of:
                attrs["split"] = f.split_of[demo]
            out.append(ForeignEpisode(path=path, name=demo, proprio=f.low_dim(demo, proprio_keys),
                                      actions=f.array(demo, action_key), attrs=attrs,
                                      source={"format": "robomimic", "top": top, "index": demo}))
        return out
    finally:
        f.close()


def _as_2d(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=np.float32)
    return a.reshape(len(a), -1)


def load_frames(path: str, source: Mapping[str, Any]) -> np.ndarray:
    """All frames ``(n, H, W, 3)`` uint8 RGB of the episode that ``source`` (a ``ForeignEpisode.source``) names."""
    fmt = source.get("format")
    if fmt == "lerobot":
        from r900ssl.data.lerobot import open_folder

        return open_folder(path).frames(int(source["index"]), str(source["top"]))
    if fmt == "robomimic":
        from r900ssl.data.robomimic import RobomimicFile

        f = RobomimicFile(path)
        try:
            return f.frames(str(source["index"]), str(source["top"]))
        finally:
            f.close()
    raise unknown_choice("episode source format", str(fmt), ("lerobot", "robomimic"))
