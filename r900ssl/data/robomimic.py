"""robomimic-layout HDF5 files (Mandlekar et al. 2021; ``robomimic/utils/dataset.py``), read with h5py.

The layout::

    data/                          attrs: total, env_args (JSON)
    data/demo_<i>/                 attrs: num_samples
    data/demo_<i>/obs/<key>        (n, ...) low-dim arrays and (n, H, W, 3) uint8 images (e.g. agentview_image)
    data/demo_<i>/actions          (n, action_dim)
    data/demo_<i>/rewards, dones   (n,) (optional)
    mask/train, mask/valid         (optional) demo names of the train / validation split

Demos are ordered as robomimic orders them, by the integer after ``demo_``. Which obs key is the
camera and which are the proprio (concatenated in the given order) is the caller's choice.

>>> f = RobomimicFile("lift/ph/image.hdf5")                                 # doctest: +SKIP
>>> f.demos[:2], f.image_keys()                                             # doctest: +SKIP
(['demo_0', 'demo_1'], ['agentview_image', 'robot0_eye_in_hand_image'])
>>> f.low_dim("demo_0", ["robot0_eef_pos", "robot0_gripper_qpos"]).shape   # doctest: +SKIP
(59, 5)
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from r900ssl.errors import DataError, unknown_choice

SPLITS = ("train", "valid")


def _demo_order(name: str) -> tuple[int, str]:
    tail = name[5:] if name.startswith("demo_") else ""
    return (int(tail), name) if tail.isdigit() else (10**12, name)


def is_robomimic_file(path: str | os.PathLike) -> bool:
    """True for an HDF5 file whose ``data`` group holds ``demo_*`` groups."""
    try:
        with h5py.File(path, "r") as f:
            return "data" in f and any(k.startswith("demo_") for k in f["data"])
    except OSError:
        return False


class RobomimicFile:
    """Random access to the demos of one robomimic-layout file (handles reopened after a fork)."""

    def __init__(self, path: str | os.PathLike):
        self.path = str(path)
        if not Path(self.path).is_file():
            raise DataError(f"robomimic file {self.path!r} does not exist")
        self._handle: h5py.File | None = None
        self._pid = os.getpid()
        f = self._file()
        if "data" not in f:
            raise DataError(f"robomimic file {self.path!r} has no 'data' group")
        self.demos = sorted(f["data"].keys(), key=_demo_order)
        if not self.demos:
            raise DataError(f"robomimic file {self.path!r} holds 0 demos")
        self.split_of: dict[str, str] = {}
        for split in SPLITS:
            if "mask" in f and split in f["mask"]:
                for raw in f["mask"][split][()]:
                    self.split_of[raw.decode() if isinstance(raw, bytes) else str(raw)] = split

    def _file(self) -> h5py.File:
        if os.getpid() != self._pid:
            self._handle, self._pid = None, os.getpid()
        if self._handle is None:
            try:
                self._handle = h5py.File(self.path, "r")
            except OSError as err:
                raise DataError(f"robomimic file {self.path!r} cannot be read as HDF5 ({err})") from None
        return self._handle

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_handle": None}

    def group(self, demo: str) -> h5py.Group:
        if demo not in self.demos:
            raise unknown_choice("robomimic demo", demo, self.demos[:5])
        return self._file()["data"][demo]

    def labels(self, demo: str) -> dict[str, Any]:
        """The demo's attributes other than ``num_samples``: the episode labels r900ssl's export writes
        (``success``, ``stage``, ``green_start``, ...; ``meta`` decoded from JSON) as plain Python values."""
        out: dict[str, Any] = {}
        for key, value in self.group(demo).attrs.items():
            if key in ("num_samples", "r900ssl_name"):
                continue
            if isinstance(value, bytes):
                value = value.decode()
            if key == "meta" and isinstance(value, str):
                value = json.loads(value)
            out[key] = value.tolist() if isinstance(value, (np.ndarray, np.generic)) else value
        return out

    def num_samples(self, demo: str) -> int:
        g = self.group(demo)
        return int(g.attrs["num_samples"]) if "num_samples" in g.attrs else int(g["actions"].shape[0])

    def obs_keys(self, demo: str | None = None) -> list[str]:
        return sorted(self.group(demo or self.demos[0])["obs"].keys())

    def image_keys(self, demo: str | None = None) -> list[str]:
        """Obs keys holding (n, H, W, 3) uint8 images."""
        obs = self.group(demo or self.demos[0])["obs"]
        return [k for k in sorted(obs.keys()) if obs[k].ndim == 4 and obs[k].shape[-1] == 3 and obs[k].dtype == np.uint8]

    def low_dim_keys(self, demo: str | None = None) -> list[str]:
        obs = self.group(demo or self.demos[0])["obs"]
        return [k for k in sorted(obs.keys()) if obs[k].ndim <= 2]

    def _dataset(self, demo: str, key: str) -> h5py.Dataset:
        g = self.group(demo)
        if key in g and isinstance(g[key], h5py.Dataset):
            return g[key]
        if key in g["obs"]:
            return g["obs"][key]
        raise unknown_choice(f"robomimic key of {demo}", key, ["actions", *self.obs_keys(demo)])

    def array(self, demo: str, key: str) -> np.ndarray:
        """``actions``/``rewards``/``dones`` or an obs key, as a (n, d) float32 array."""
        a = np.asarray(self._dataset(demo, key)[()], dtype=np.float32)
        return a.reshape(len(a), -1)

    def low_dim(self, demo: str, keys: Sequence[str]) -> np.ndarray:
        """The obs ``keys`` of ``demo`` concatenated along the last axis: (n, sum of widths) float32."""
        if not keys:
            raise DataError(f"robomimic file {self.path!r}: no proprio keys given; choose from {self.low_dim_keys()}")
        return np.concatenate([self.array(demo, k) for k in keys], axis=1)

    def frames(self, demo: str, key: str, index: slice | Sequence[int] | None = None) -> np.ndarray:
        ds = self._dataset(demo, key)
        if ds.ndim != 4 or ds.shape[-1] != 3:
            raise DataError(f"robomimic {demo}/obs/{key} has shape {ds.shape}; expected (n, H, W, 3) images")
        return np.asarray(ds[()] if index is None else ds[index], dtype=np.uint8)

    def close(self) -> None:
        if self._handle is not None:
            self._handle.close()
            self._handle = None
