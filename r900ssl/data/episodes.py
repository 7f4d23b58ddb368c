"""The episode store: R900 recordings as HDF5 files in the robomimic layout (paper Tab. III).

One file holds any number of episodes::

    data/                                  attrs: total (frames in the file), format
    data/<episode>/                        attrs: success, task, subtask, stage, green_start,
                                                  red_start, seed, num_samples, meta (JSON)
    data/<episode>/obs/top_rgb             (n, H, W, 3) uint8   top camera
    data/<episode>/obs/bottom_rgb          (n, H, W, 3) uint8   bottom camera (optional)
    data/<episode>/obs/proprio             (n, 5) float32       [x, y, z, yaw, gripper]
    data/<episode>/obs/flags               (n, 3) uint8         grasped, placed, stacked (optional)
    data/<episode>/actions                 (n, 5) float32       commanded absolute target, 10 Hz

Images are chunked one frame per chunk, so :meth:`EpisodeReader.frame` reads one frame from disk and
nothing else. :class:`EpisodeWriter` writes to ``<path>.tmp-<pid>-<random>`` in the same directory and
renames it to ``<path>`` only when its ``with`` block ends cleanly, so a crash never leaves a
half-written file under the final name.

>>> import numpy as np, tempfile, os
>>> n = 4
>>> ep = Episode(name="ep_0000", top_rgb=np.zeros((n, 8, 8, 3), np.uint8),
...              proprio=np.zeros((n, 5), np.float32), actions=np.zeros((n, 5), np.float32),
...              attrs={"success": True, "task": "push", "subtask": "full", "stage": "demo", "seed": 0})
>>> path = os.path.join(tempfile.mkdtemp(), "demo.hdf5")
>>> with EpisodeWriter(path) as w:
...     w.write(ep)
>>> r = EpisodeReader(path)
>>> r.names(), r.frame("ep_0000", 3).shape, r.attrs("ep_0000")["success"]
(['ep_0000'], (8, 8, 3), True)
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Self

import h5py
import numpy as np

from r900ssl.errors import DataError, unknown_choice
from r900ssl.io import fsync_path, replace_durably, temp_sibling
from r900ssl.spec import ACTION_DIM, PROPRIO_DIM

FORMAT = "r900ssl-episodes/1"
EPISODE_SUFFIXES = (".hdf5", ".h5")
TASKS = ("stack_two_layer", "stack_extended", "push")
SUBTASKS = ("grasp", "stack", "full")
CAMERAS = ("top", "bottom")
FIELDS = ("top_rgb", "bottom_rgb", "proprio", "actions", "flags")
# Where each array field lives inside data/<episode>/.
_FIELD_PATH = {
    "top_rgb": "obs/top_rgb",
    "bottom_rgb": "obs/bottom_rgb",
    "proprio": "obs/proprio",
    "flags": "obs/flags",
    "actions": "actions",
}
_OPTIONAL_FIELDS = ("bottom_rgb", "flags")
# Attributes every episode carries; start positions may be absent only for the pushing task.
_REQUIRED_ATTRS = ("success", "task", "subtask", "stage", "seed")
_START_ATTRS = ("green_start", "red_start")
# Bookkeeping attributes the writer sets itself.
_RESERVED_ATTRS = ("num_samples",)


@dataclass
class Episode:
    """One recorded episode. Arrays are numpy arrays, or lazy ``h5py.Dataset`` objects when the
    episode comes from ``EpisodeReader[name]`` (slice them, or ``np.asarray`` them, to read).

    ``attrs`` holds the labels (``success``, ``task``, ``subtask``, ``stage``, ``green_start``,
    ``red_start``, ``seed``) and any extra scalar labels; ``attrs["meta"]`` may be any JSON-able dict.
    Fields that are not stored or not loaded are ``None``.
    """

    name: str
    top_rgb: Any = None
    proprio: Any = None
    actions: Any = None
    bottom_rgb: Any = None
    flags: Any = None
    attrs: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        for name in FIELDS:
            value = getattr(self, name)
            if value is not None:
                return int(value.shape[0])
        return int(self.attrs.get("num_samples", 0))

    def camera(self, camera: str) -> Any:
        """The image array of ``camera`` (``top`` or ``bottom``)."""
        if camera not in CAMERAS:
            raise unknown_choice("camera", camera, CAMERAS)
        return getattr(self, f"{camera}_rgb")


# ----------------------------------------------------------------------------------------------
# validation


def _expected_shape(field_name: str, n: str | int, image_hw: tuple[int, int] | None) -> str:
    if field_name in ("top_rgb", "bottom_rgb"):
        return f"({n}, H, W, 3)" if image_hw is None else f"({n}, {image_hw[0]}, {image_hw[1]}, 3)"
    width = {"proprio": PROPRIO_DIM, "actions": ACTION_DIM, "flags": 3}[field_name]
    return f"({n}, {width})"


_DTYPES = {
    "top_rgb": np.uint8,
    "bottom_rgb": np.uint8,
    "proprio": np.float32,
    "actions": np.float32,
    "flags": np.uint8,
}


def _check_array(episode: str, field_name: str, shape: tuple, dtype: np.dtype, n: int | None) -> int:
    """Check one field's shape and dtype (metadata only); return its length n."""
    expected_dtype = np.dtype(_DTYPES[field_name])
    n_text = "n" if n is None else n
    if field_name in ("top_rgb", "bottom_rgb"):
        ok = len(shape) == 4 and shape[3] == 3 and shape[1] > 0 and shape[2] > 0
    else:
        ok = (
            len(shape) == 2
            and shape[1] == {"proprio": PROPRIO_DIM, "actions": ACTION_DIM, "flags": 3}[field_name]
        )
    if ok and n is not None and shape[0] != n:
        ok = False
    if not ok:
        raise DataError(
            f"episode {episode!r}: {field_name} has shape {tuple(shape)}, "
            f"expected {_expected_shape(field_name, n_text, None)}"
        )
    if np.dtype(dtype) != expected_dtype:
        raise DataError(
            f"episode {episode!r}: {field_name} has dtype {np.dtype(dtype)}, expected {expected_dtype}"
        )
    return int(shape[0])


def _check_attrs(episode: str, attrs: dict[str, Any]) -> None:
    missing = [k for k in _REQUIRED_ATTRS if k not in attrs]
    if attrs.get("task") != "push":
        missing += [k for k in _START_ATTRS if k not in attrs]
    if missing:
        raise DataError(f"episode {episode!r}: missing attribute(s) {', '.join(missing)}")
    if attrs["task"] not in TASKS:
        raise DataError(
            f"episode {episode!r}: attribute task is {attrs['task']!r}; choices: {', '.join(TASKS)}"
        )
    if attrs["subtask"] not in SUBTASKS:
        raise DataError(
            f"episode {episode!r}: attribute subtask is {attrs['subtask']!r}; choices: {', '.join(SUBTASKS)}"
        )
    if not isinstance(attrs["success"], (bool, np.bool_)):
        raise DataError(f"episode {episode!r}: attribute success is {attrs['success']!r}, expected a bool")
    if not isinstance(attrs["stage"], str) or not attrs["stage"]:
        raise DataError(f"episode {episode!r}: attribute stage is {attrs['stage']!r}, expected a string")
    if isinstance(attrs["seed"], (bool, np.bool_)) or not isinstance(attrs["seed"], (int, np.integer)):
        raise DataError(f"episode {episode!r}: attribute seed is {attrs['seed']!r}, expected an int")
    for key in _START_ATTRS:
        if key in attrs:
            value = np.asarray(attrs[key])
            if value.shape != (3,) or not np.issubdtype(value.dtype, np.number):
                raise DataError(
                    f"episode {episode!r}: attribute {key} has shape {value.shape}, expected 3 numbers (metres)"
                )
    for key, value in attrs.items():
        if key in _RESERVED_ATTRS:
            raise DataError(f"episode {episode!r}: attribute {key!r} is set by the writer; remove it")
        if key == "meta":
            try:
                json.dumps(value)
            except TypeError as err:
                raise DataError(
                    f"episode {episode!r}: attribute meta is not JSON-serialisable ({err})"
                ) from None
        elif key not in _START_ATTRS and not isinstance(value, (bool, int, float, str, np.generic)):
            raise DataError(
                f"episode {episode!r}: attribute {key!r} is a {type(value).__name__}; "
                "expected a scalar or string (put structured data in attrs['meta'])"
            )


def validate_episode(ep: Episode) -> int:
    """Check shapes, dtypes and labels of an episode; return its length. Raises a one-line DataError."""
    if not isinstance(ep.name, str) or not ep.name or "/" in ep.name:
        raise DataError(f"episode name {ep.name!r} must be a non-empty string without '/'")
    n = None
    for name in FIELDS:
        value = getattr(ep, name)
        if value is None:
            if name not in _OPTIONAL_FIELDS:
                raise DataError(
                    f"episode {ep.name!r}: {name} is missing, expected {_expected_shape(name, 'n', None)}"
                )
            continue
        if not hasattr(value, "shape") or not hasattr(value, "dtype"):
            raise DataError(
                f"episode {ep.name!r}: {name} is a {type(value).__name__}, expected a numpy array"
            )
        # Cameras may differ in resolution (the real cell: 1280x720 top, 640x480 bottom); n may not.
        n = _check_array(ep.name, name, tuple(value.shape), value.dtype, n)
    if n == 0:
        raise DataError(f"episode {ep.name!r}: has 0 frames, expected at least 1")
    _check_attrs(ep.name, ep.attrs)
    return int(n)


# ----------------------------------------------------------------------------------------------
# writing


def _to_h5_attr(value: Any) -> Any:
    if isinstance(value, (bool, np.bool_)):
        return np.bool_(value)
    if isinstance(value, (list, tuple, np.ndarray)):
        return np.asarray(value, dtype=np.float64)
    return value


def _from_h5_attr(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return tuple(float(v) for v in value)
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.generic):
        return value.item()
    return value


class EpisodeWriter:
    """Write episodes to one HDF5 file, atomically.

    Everything goes to a temporary file beside ``path``; on a clean exit from the ``with`` block (or
    :meth:`close`) it is fsynced and ``os.replace``d onto ``path``. On an exception (or
    :meth:`abort`) the temporary file is removed and ``path`` is left as it was. ``append=True``
    starts from a copy of an existing ``path`` and adds episodes to it.

    ``compression`` applies to the image fields (``"lzf"``: fast, h5py-only; ``"gzip"``: portable;
    ``None``: raw).
    """

    def __init__(self, path: str | os.PathLike, append: bool = False, compression: str | None = "lzf"):
        self.path = Path(path)
        if compression not in ("lzf", "gzip", None):
            raise unknown_choice("compression", compression, ["lzf", "gzip", "None"])
        if not self.path.parent.is_dir():
            raise DataError(
                f"episode file {str(self.path)!r}: directory {str(self.path.parent)!r} does not exist"
            )
        self.compression = compression
        self.tmp_path = temp_sibling(self.path)  # h5py opens files by name, so no atomic_open here
        if append and self.path.exists():
            shutil.copyfile(self.path, self.tmp_path)
            self._file = h5py.File(self.tmp_path, "a")
        else:
            self._file = h5py.File(self.tmp_path, "w")
        self._file.attrs["format"] = FORMAT
        self._data = self._file.require_group("data")
        self._total = int(self._data.attrs.get("total", 0))
        self._closed = False
        self.names: list[str] = []

    def write(self, ep: Episode) -> None:
        """Validate ``ep`` and add it to the file (raises DataError on a bad or duplicate episode)."""
        if self._closed:
            raise DataError(f"episode file {str(self.path)!r}: writer is already closed")
        n = validate_episode(ep)
        if ep.name in self._data:
            raise DataError(
                f"episode {ep.name!r}: already in {str(self.path)!r}; episode names must be unique"
            )
        group = self._data.create_group(ep.name)
        for name in FIELDS:
            value = getattr(ep, name)
            if value is None:
                continue
            value = np.asarray(value)
            if name.endswith("_rgb"):
                group.create_dataset(
                    _FIELD_PATH[name], data=value, chunks=(1, *value.shape[1:]), compression=self.compression
                )
            else:
                group.create_dataset(_FIELD_PATH[name], data=value)
        for key, value in ep.attrs.items():
            group.attrs[key] = json.dumps(value) if key == "meta" else _to_h5_attr(value)
        group.attrs["num_samples"] = n
        self._total += n
        self._data.attrs["total"] = self._total
        self.names.append(ep.name)

    def close(self) -> Path:
        """Flush, fsync and move the file to its final name; return that path."""
        if self._closed:
            return self.path
        self._file.close()
        self._closed = True
        fsync_path(self.tmp_path)
        replace_durably(self.tmp_path, self.path)
        return self.path

    def abort(self) -> None:
        """Drop everything written; ``path`` is left untouched."""
        if not self._closed:
            self._closed = True
            # The file may be in a broken state; removing it is all that matters.
            with contextlib.suppress(OSError, RuntimeError, ValueError):
                self._file.close()
        self.tmp_path.unlink(missing_ok=True)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


# ----------------------------------------------------------------------------------------------
# reading


def episode_files(source: str | os.PathLike | Sequence[str | os.PathLike]) -> list[Path]:
    """Resolve a file, a directory of ``*.hdf5``/``*.h5`` files, or a list of either to sorted files."""
    sources = [source] if isinstance(source, (str, os.PathLike)) else list(source)
    if not sources:
        raise DataError("episode source is an empty list, expected episode files or directories")
    files: list[Path] = []
    for item in sources:
        path = Path(item)
        if path.is_dir():
            found = sorted(p for p in path.iterdir() if p.suffix in EPISODE_SUFFIXES and p.is_file())
            if not found:
                raise DataError(f"episode directory {str(path)!r} holds no *.hdf5 or *.h5 files")
            files.extend(found)
        elif path.is_file():
            files.append(path)
        else:
            raise DataError(f"episode path {str(path)!r} does not exist")
    return files


class EpisodeReader:
    """Random access to the episodes of one or more HDF5 files, without loading whole files.

    Opening reads only the HDF5 metadata (names, shapes, dtypes) and checks it; image data is read
    when asked for, one frame at a time if you like. Episode names must be unique over all files.
    File handles are reopened after a fork, so a reader can be shared with DataLoader workers.
    """

    def __init__(self, source: str | os.PathLike | Sequence[str | os.PathLike]):
        self.files = episode_files(source)
        self._where: dict[str, int] = {}
        self._lengths: dict[str, int] = {}
        self._handles: dict[int, h5py.File] = {}
        self._pid = os.getpid()
        for index, path in enumerate(self.files):
            f = self._open(index)
            if "data" not in f:
                raise DataError(f"episode file {str(path)!r} has no 'data' group (not an episode file)")
            for name in sorted(f["data"].keys()):
                if name in self._where:
                    other = self.files[self._where[name]]
                    raise DataError(
                        f"episode {name!r} is in both {str(other)!r} and {str(path)!r}; names must be unique"
                    )
                self._where[name] = index
                self._lengths[name] = self._check_stored(name, f["data"][name])

    def _open(self, index: int) -> h5py.File:
        if os.getpid() != self._pid:  # forked: the parent's handles must not be used here
            self._handles = {}
            self._pid = os.getpid()
        handle = self._handles.get(index)
        if handle is None:
            try:
                handle = h5py.File(self.files[index], "r")
            except OSError as err:
                raise DataError(
                    f"episode file {str(self.files[index])!r} cannot be read as HDF5 ({err})"
                ) from None
            self._handles[index] = handle
        return handle

    @staticmethod
    def _check_stored(name: str, group: h5py.Group) -> int:
        n = None
        for field_name in FIELDS:
            key = _FIELD_PATH[field_name]
            if key not in group:
                if field_name not in _OPTIONAL_FIELDS:
                    raise DataError(f"episode {name!r}: {field_name} is missing from the file")
                continue
            ds = group[key]
            n = _check_array(name, field_name, ds.shape, ds.dtype, n)
        return int(n)

    def _group(self, name: str) -> h5py.Group:
        if name not in self._where:
            raise DataError(
                f"episode {name!r} not found; {len(self)} episodes, e.g. {', '.join(self.names()[:3])}"
            )
        return self._open(self._where[name])["data"][name]

    def names(self) -> list[str]:
        return sorted(self._where)

    def __len__(self) -> int:
        return len(self._where)

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __contains__(self, name: object) -> bool:
        return name in self._where

    def num_frames(self, name: str) -> int:
        self._group(name)
        return self._lengths[name]

    def path_of(self, name: str) -> Path:
        self._group(name)
        return self.files[self._where[name]]

    def attrs(self, name: str) -> dict[str, Any]:
        """The episode's labels (no image data is read). Vectors come back as tuples of floats."""
        out: dict[str, Any] = {}
        for key, value in self._group(name).attrs.items():
            out[key] = json.loads(value) if key == "meta" else _from_h5_attr(value)
        return out

    def __getitem__(self, name: str) -> Episode:
        """The episode with lazy ``h5py.Dataset`` arrays (read on slicing)."""
        group = self._group(name)
        arrays = {f: group.get(_FIELD_PATH[f]) for f in FIELDS}
        return Episode(name=name, attrs=self.attrs(name), **arrays)

    def load(self, name: str, fields: Iterable[str] | None = None) -> Episode:
        """The episode with the requested ``fields`` read into numpy arrays (default: all stored)."""
        fields = FIELDS if fields is None else tuple(fields)
        for f in fields:
            if f not in FIELDS:
                raise unknown_choice("episode field", f, FIELDS)
        group = self._group(name)
        arrays: dict[str, Any] = {}
        for f in fields:
            if _FIELD_PATH[f] not in group:
                if f in _OPTIONAL_FIELDS and fields is FIELDS:
                    continue
                raise DataError(f"episode {name!r}: {f} is not stored in {str(self.path_of(name))!r}")
            arrays[f] = group[_FIELD_PATH[f]][()]
        return Episode(name=name, attrs=self.attrs(name), **arrays)

    def frame(self, name: str, i: int, camera: str = "top") -> np.ndarray:
        """Frame ``i`` of ``camera`` as an (H, W, 3) uint8 array; reads only that frame."""
        if camera not in CAMERAS:
            raise unknown_choice("camera", camera, CAMERAS)
        group = self._group(name)
        key = _FIELD_PATH[f"{camera}_rgb"]
        if key not in group:
            raise DataError(f"episode {name!r}: {camera}_rgb is not stored in {str(self.path_of(name))!r}")
        n = self._lengths[name]
        if not -n <= i < n:
            raise DataError(f"episode {name!r}: frame {i} out of range, expected 0 <= i < {n}")
        return group[key][i]

    def close(self) -> None:
        for handle in self._handles.values():
            handle.close()
        self._handles = {}

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
