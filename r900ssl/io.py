"""Files that are never half-written, checkpoints that never run code, and values made JSON-able.

Every writer in the toolkit goes through :func:`atomic_write_bytes` (or its text/JSON/``torch.save``
forms): the data goes to a temporary file in the destination's folder (``<name>.tmp-<random>``), is
fsynced, and is ``os.replace``d onto the destination, which is atomic on one POSIX file system. A reader
sees the old file or the new one, never a mix; an exception (or a kill) leaves the old file untouched,
and on an exception the temporary file is removed. The new file gets the usual ``0o666 & ~umask``
permissions (``mkstemp`` alone would leave it ``0o600``).

>>> import tempfile, pathlib
>>> p = pathlib.Path(tempfile.mkdtemp()) / "a.json"
>>> atomic_write_json(p, {"b": 1})
>>> p.read_text()
'{\\n  "b": 1\\n}\\n'
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import tempfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

from r900ssl.errors import DataError

TMP_MARK = ".tmp-"  # every temporary file of an atomic write has this in its name


def temp_sibling(path: str | os.PathLike) -> Path:
    """A fresh name for a temporary sibling of ``path`` (same folder, so ``os.replace`` stays atomic).

    For writers that cannot write through a file descriptor (h5py opens the file by name)."""
    path = Path(path)
    return path.with_name(f"{path.name}{TMP_MARK}{os.getpid()}-{os.urandom(4).hex()}")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def fsync_path(path: str | os.PathLike) -> None:
    """Flush a file's data, or a folder's entry table (so a rename in it survives a power cut), to disk;
    a no-op where the platform refuses."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def replace_durably(tmp: str | os.PathLike, path: str | os.PathLike) -> None:
    """``os.replace(tmp, path)`` with the usual permissions and the folder's entry fsynced."""
    os.chmod(tmp, 0o666 & ~_umask())
    os.replace(tmp, path)
    fsync_path(Path(path).parent)


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "wb", **kwargs: Any) -> Iterator[IO]:
    """Open a temporary sibling of ``path`` for writing; on a clean exit it is fsynced and replaces
    ``path``, on an exception it is removed and ``path`` keeps its old content."""
    if "w" not in mode:
        raise ValueError(f"atomic_open writes only; mode {mode!r} has no 'w'")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + TMP_MARK, dir=path.parent)
    try:
        with os.fdopen(fd, mode, **kwargs) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        replace_durably(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_open(path, "wb") as f:
        f.write(data)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    atomic_write_bytes(path, text.encode())


def atomic_write_json(
    path: str | os.PathLike,
    obj: Any,
    *,
    indent: int | None = 2,
    sort_keys: bool = True,
    allow_nan: bool = True,
) -> None:
    """Write ``obj`` as JSON (plus a newline) atomically; ``obj`` must already be JSON-able (see
    :func:`to_plain`). ``allow_nan=False`` refuses NaN and infinities (strict JSON has no such numbers;
    Python's reader accepts them)."""
    try:
        text = json.dumps(obj, indent=indent, sort_keys=sort_keys, allow_nan=allow_nan)
    except (TypeError, ValueError) as err:
        raise DataError(f"cannot write {os.fspath(path)!r} as JSON: {err}") from None
    atomic_write_text(path, text + "\n")


def atomic_torch_save(obj: Any, path: str | os.PathLike) -> None:
    """``torch.save(obj, path)`` atomically."""
    import torch

    with atomic_open(path, "wb") as f:
        torch.save(obj, f)


def safe_torch_load(
    path: str | os.PathLike, map_location: Any = None, *, safe_globals: Sequence[Any] = ()
) -> Any:
    """``torch.load(path, weights_only=True)``: tensors, containers and plain values only, no code runs.

    ``safe_globals`` admits a few more classes (e.g. ``argparse.Namespace``). A missing, truncated or
    otherwise unreadable file, or one whose unpickling needs other code, raises a one-line DataError.
    """
    import torch

    path = Path(path)
    if not path.is_file():
        raise DataError(f"checkpoint {str(path)!r} does not exist")
    try:
        with torch.serialization.safe_globals(list(safe_globals)):
            return torch.load(path, map_location=map_location, weights_only=True)
    except Exception as err:  # noqa: BLE001 - unpickling errors come in many types; keep their first line
        text = str(err).strip()
        first = text.splitlines()[0] if text else type(err).__name__
        raise DataError(f"cannot read checkpoint {str(path)!r} with weights_only=True: {first}") from None


def to_plain(x: Any, *, finite: bool = False, fallback: Callable[[Any], Any] = str) -> Any:
    """``x`` as plain Python that ``json.dumps`` and ``torch.load(weights_only=True)`` accept.

    OmegaConf containers are resolved; mappings become dicts with string keys; tuples, lists and sets
    become lists (sets sorted when they can be); numpy scalars and 0-d tensors become Python numbers,
    arrays and tensors nested lists; paths strings; dataclass instances dicts of their fields. With
    ``finite=True`` NaN and infinities become None (strict JSON). Anything else goes through
    ``fallback`` (``str`` by default).

    >>> import numpy as np
    >>> to_plain({"a": (np.float32(0.5), np.arange(2)), 1: float("nan")}, finite=True)
    {'a': [0.5, [0, 1]], '1': None}
    """

    def conv(v: Any) -> Any:
        if v is None or isinstance(v, (bool, str)):
            return v
        if isinstance(v, int):
            return int(v)
        if isinstance(v, float):
            return None if finite and not math.isfinite(v) else float(v)
        if isinstance(v, Path):
            return str(v)
        if _is_omegaconf(v):
            from omegaconf import OmegaConf

            return conv(OmegaConf.to_container(v, resolve=True))
        if isinstance(v, Mapping):
            return {str(k): conv(w) for k, w in v.items()}
        if isinstance(v, (list, tuple)):
            return [conv(w) for w in v]
        if isinstance(v, (set, frozenset)):
            try:
                items = sorted(v)
            except TypeError:
                items = list(v)
            return [conv(w) for w in items]
        if dataclasses.is_dataclass(v) and not isinstance(v, type):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v)}
        module = type(v).__module__
        if (module == "numpy" or module.startswith(("numpy.", "torch"))) and hasattr(v, "tolist"):
            if hasattr(v, "detach"):
                v = v.detach().cpu()
            return conv(v.tolist())
        if hasattr(v, "__fspath__"):
            return os.fspath(v)
        return fallback(v)

    return conv(x)


def _is_omegaconf(v: Any) -> bool:
    module = type(v).__module__
    if not module.startswith("omegaconf"):
        return False
    from omegaconf import OmegaConf

    return OmegaConf.is_config(v)
