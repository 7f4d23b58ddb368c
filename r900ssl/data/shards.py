"""Webdataset frame shards: ``frames-%06d.tar`` files of ``<key>.jpg`` + ``<key>.json`` samples.

The tar files are written byte by byte here rather than with ``tarfile``/``webdataset.TarWriter``
so that they are deterministic: every member header has the same mtime, uid, gid, mode and owner
names, so the same frames and settings always give byte-identical shards (and the same sha256). A
shard is written to ``.frames-%06d.tar.partial`` and renamed to its final name only when complete,
so a reader never sees a half-written shard.

>>> import numpy as np, tempfile
>>> out = tempfile.mkdtemp()
>>> with ShardWriter(out, frames_per_shard=2) as w:
...     for i in range(3):
...         _ = w.add(np.zeros((8, 8, 3), np.uint8), {"source": "sim", "frame": i})
>>> [(s.name, s.frames) for s in w.shards]
[('frames-000000.tar', 2), ('frames-000001.tar', 1)]
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import json
import os
import tarfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, BinaryIO, Self

import cv2
import numpy as np

from r900ssl.errors import ConfigError, DataError
from r900ssl.io import atomic_write_json, replace_durably

SHARD_PATTERN = "frames-%06d.tar"
# Fixed member metadata: shards must not depend on when or by whom they were written.
TAR_MTIME = 1577836800  # 2020-01-01 UTC; 0 makes some tar tools warn about an implausible date
TAR_MODE = 0o644
_BLOCK = tarfile.BLOCKSIZE  # 512
_RECORD = tarfile.RECORDSIZE  # 10240: tar files are padded to a whole record, as GNU tar does
# Every sample's JSON carries these keys (None where a source has no such notion).
META_KEYS = ("source", "episode", "frame", "timestamp", "camera")


@dataclass(frozen=True)
class ShardInfo:
    """A completed shard: its number, path, frame count, sha256 and size in bytes."""

    index: int
    path: str
    frames: int
    sha256: str
    bytes: int

    @property
    def name(self) -> str:
        return os.path.basename(self.path)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def shard_name(index: int) -> str:
    return SHARD_PATTERN % index


def sample_key(shard: int, slot: int) -> str:
    """Webdataset key of a sample: shard number and slot in the shard (no dots: webdataset splits
    the extension at the first dot)."""
    return f"{shard:06d}-{slot:06d}"


_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameters (malloc.h)
_malloc_tuned = False


def keep_frame_buffers() -> bool:
    """Let glibc's malloc reuse freed frame-sized buffers instead of unmapping and remapping them.

    A 720p frame converted to BGR is a fresh 2.7 MB buffer (FFmpeg's, then OpenCV's and numpy's
    smaller ones) per frame, and a loader batch of two 224-px views two fresh 9.6 MB arrays. With
    glibc's defaults such buffers are often returned to the kernel and faulted in again: about 260
    minor page faults per frame, a fifth of the sharder's CPU time spent in the kernel. Serving
    allocations up to 32 MB from the heap and keeping up to 64 MB of free heap mapped removes them
    (at most 64 MB more resident memory). Called by the sharding jobs and the loader streams (once
    per process); a no-op (False) where the C library has no ``mallopt`` (not glibc)."""
    global _malloc_tuned
    if _malloc_tuned:
        return True
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    _malloc_tuned = bool(mallopt(_M_MMAP_THRESHOLD, 32 << 20)) and bool(mallopt(_M_TRIM_THRESHOLD, 64 << 20))
    return _malloc_tuned


def check_jpeg_quality(quality: int) -> int:
    if isinstance(quality, bool) or not isinstance(quality, int) or not 1 <= quality <= 100:
        raise ConfigError(f"jpeg_quality={quality!r}, expected an integer in 1..100")
    return quality


def encode_jpeg_bgr(bgr: np.ndarray, quality: int) -> bytes:
    """JPEG bytes of an (H, W, 3) uint8 BGR image (OpenCV's libjpeg: deterministic for a build)."""
    ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:  # pragma: no cover - OpenCV only fails here on invalid arrays, checked by callers
        raise DataError(f"JPEG encoding failed for an image of shape {bgr.shape}")
    return buf.tobytes()


def meta_json(meta: dict[str, Any]) -> bytes:
    """Canonical JSON of a sample's metadata (sorted keys, no spaces): same dict, same bytes."""
    full = dict.fromkeys(META_KEYS)
    full.update(meta)
    try:
        return json.dumps(full, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()
    except (TypeError, ValueError) as err:
        raise DataError(f"sample metadata {meta!r} is not JSON-serialisable ({err})") from None


# The fixed fields of a regular-file USTAR header as ``tarfile`` writes them: mode, uid and gid at
# 100..124; mtime at 136..148; type, empty link name, magic, version and empty owner names at
# 156..329 (the device numbers stay NUL, as tarfile leaves them for regular files). Only the name,
# size and checksum change from member to member.
_HEAD_IDS = b"%07o\0%07o\0%07o\0" % (TAR_MODE, 0, 0)
_HEAD_MTIME = b"%011o\0" % TAR_MTIME
_HEAD_TAIL = b"0" + bytes(100) + b"ustar\x0000" + bytes(64)
_HEAD_SUM = sum(_HEAD_IDS) + sum(_HEAD_MTIME) + sum(_HEAD_TAIL) + 8 * 32  # checksum field as spaces
_PADS = [bytes(n) for n in range(_BLOCK)]


def tar_header(name: str, size: int) -> bytes:
    """The 512-byte USTAR header of a regular file with fixed metadata: the bytes that
    ``tarfile.TarInfo.tobuf(USTAR_FORMAT)`` gives, built directly for short ASCII names (the sample
    names), through ``tarfile`` otherwise."""
    raw = name.encode("utf-8")
    if len(raw) < 100 and raw.isascii() and size < 8**11:
        size_field = b"%011o\0" % size
        checksum = sum(raw) + sum(size_field) + _HEAD_SUM
        fields = (
            raw.ljust(100, b"\0"),
            _HEAD_IDS,
            size_field,
            _HEAD_MTIME,
            b"%06o\0 " % checksum,
            _HEAD_TAIL,
        )
        return b"".join(fields).ljust(_BLOCK, b"\0")
    info = tarfile.TarInfo(name)
    info.size = size
    info.mtime = TAR_MTIME
    info.mode = TAR_MODE
    info.uid = info.gid = 0
    info.uname = info.gname = ""
    return info.tobuf(format=tarfile.USTAR_FORMAT, encoding="utf-8", errors="strict")


def tar_member_parts(name: str, data: bytes) -> tuple[bytes, bytes, bytes]:
    """One tar member as ``(header, data, padding to 512 bytes)``: written one after the other, the
    data is never copied into a joined buffer."""
    return tar_header(name, len(data)), data, _PADS[(-len(data)) % _BLOCK]


def tar_member(name: str, data: bytes) -> bytes:
    """One tar member (USTAR header + data padded to 512 bytes) with fixed metadata."""
    return b"".join(tar_member_parts(name, data))


def sample_parts(key: str, jpeg: bytes, meta: dict[str, Any]) -> tuple[bytes, ...]:
    """The two tar members of one sample, ``<key>.jpg`` then ``<key>.json``, as consecutive parts."""
    return tar_member_parts(f"{key}.jpg", jpeg) + tar_member_parts(f"{key}.json", meta_json(meta))


def sample_bytes(key: str, jpeg: bytes, meta: dict[str, Any]) -> bytes:
    """The two tar members of one sample: ``<key>.jpg`` then ``<key>.json``."""
    return b"".join(sample_parts(key, jpeg, meta))


def tar_trailer(length: int) -> bytes:
    """End-of-archive marker (two zero blocks) plus padding to a whole record for a body of ``length``."""
    end = length + 2 * _BLOCK
    return b"\0" * (2 * _BLOCK + (-end) % _RECORD)


class HashingFile:
    """A binary file opened for writing that keeps the sha256 and length of what was written."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self._f: BinaryIO = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._sha = hashlib.sha256()
        self.length = 0

    def write(self, data: bytes) -> None:
        self._f.write(data)
        self._sha.update(data)
        self.length += len(data)

    def write_parts(self, parts: tuple[bytes, ...]) -> None:
        """Write ``parts`` one after the other (the bytes of ``b"".join(parts)``, without joining)."""
        for data in parts:
            self._f.write(data)
            self._sha.update(data)
            self.length += len(data)

    def hexdigest(self) -> str:
        return self._sha.hexdigest()

    def close(self, fsync: bool = True) -> None:
        if self._f.closed:
            return
        self._f.flush()
        if fsync:
            os.fsync(self._f.fileno())
        self._f.close()


def sha256_file(path: str | os.PathLike, chunk: int = 1 << 20) -> str:
    sha = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            sha.update(block)
    return sha.hexdigest()


def _check_rgb(rgb: Any) -> np.ndarray:
    if not isinstance(rgb, np.ndarray):
        raise DataError(f"frame is a {type(rgb).__name__}, expected an (H, W, 3) uint8 numpy array")
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.shape[0] == 0 or rgb.shape[1] == 0:
        raise DataError(f"frame has shape {rgb.shape}, expected (H, W, 3)")
    if rgb.dtype != np.uint8:
        raise DataError(f"frame has dtype {rgb.dtype}, expected uint8")
    return rgb


class ShardWriter:
    """Append RGB frames to numbered shards of ``frames_per_shard`` samples each.

    ``add(rgb, meta)`` JPEG-encodes the (H, W, 3) uint8 RGB frame and stores it with its metadata
    (keys ``source``, ``episode``, ``frame``, ``timestamp``, ``camera``; missing ones are null).
    Shards are numbered from ``start_shard``, so several writers (e.g. one per simulator process)
    can fill one directory with disjoint numbers. ``close()`` completes the last, shorter shard and
    returns all completed shards; leaving the ``with`` block by an exception removes only the
    partial shard. Call :func:`write_index` afterwards for an ``index.json``.
    """

    def __init__(
        self,
        output_dir: str | os.PathLike,
        frames_per_shard: int = 10000,
        jpeg_quality: int = 90,
        start_shard: int = 0,
    ):
        if (
            isinstance(frames_per_shard, bool)
            or not isinstance(frames_per_shard, int)
            or frames_per_shard < 1
        ):
            raise ConfigError(f"frames_per_shard={frames_per_shard!r}, expected a positive integer")
        if isinstance(start_shard, bool) or not isinstance(start_shard, int) or start_shard < 0:
            raise ConfigError(f"start_shard={start_shard!r}, expected a non-negative integer")
        self.output_dir = Path(output_dir)
        self.output_dir.mkdir(parents=True, exist_ok=True)
        self.frames_per_shard = frames_per_shard
        self.jpeg_quality = check_jpeg_quality(jpeg_quality)
        self.shards: list[ShardInfo] = []
        self._index = start_shard
        self._file: HashingFile | None = None
        self._count = 0
        self._closed = False

    def _partial_path(self, index: int) -> Path:
        return self.output_dir / f".{shard_name(index)}.partial"

    def add(self, rgb: np.ndarray, meta: dict[str, Any] | None = None) -> str:
        """Store one RGB frame; return its sample key."""
        if self._closed:
            raise DataError(f"ShardWriter for {str(self.output_dir)!r} is already closed")
        rgb = _check_rgb(rgb)
        bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
        return self.add_encoded(encode_jpeg_bgr(bgr, self.jpeg_quality), meta or {})

    def add_encoded(self, jpeg: bytes, meta: dict[str, Any]) -> str:
        """Store an already JPEG-encoded frame; return its sample key."""
        if self._file is None:
            final = self.output_dir / shard_name(self._index)
            if final.exists():
                raise DataError(f"shard {str(final)!r} already exists; completed shards are never rewritten")
            self._file = HashingFile(self._partial_path(self._index))
        key = sample_key(self._index, self._count)
        self._file.write_parts(sample_parts(key, jpeg, meta))
        self._count += 1
        if self._count == self.frames_per_shard:
            self._finish()
        return key

    def _finish(self) -> None:
        assert self._file is not None
        self._file.write(tar_trailer(self._file.length))
        self._file.close()
        final = self.output_dir / shard_name(self._index)
        replace_durably(self._file.path, final)
        self.shards.append(
            ShardInfo(self._index, str(final), self._count, self._file.hexdigest(), self._file.length)
        )
        self._file = None
        self._count = 0
        self._index += 1

    def close(self) -> list[ShardInfo]:
        """Complete the current shard (if it has frames) and return every completed shard."""
        if not self._closed:
            if self._file is not None:
                self._finish()
            self._closed = True
        return list(self.shards)

    def abort(self) -> None:
        """Remove the partial shard; completed shards stay."""
        if self._file is not None:
            self._file.close(fsync=False)
            with contextlib.suppress(FileNotFoundError):
                self._file.path.unlink()
            self._file = None
        self._closed = True

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


INDEX_NAME = "index.json"


def write_index(
    output_dir: str | os.PathLike,
    shards: list[ShardInfo],
    config: dict[str, Any] | None = None,
    skipped: list[dict[str, Any]] | None = None,
    truncated: list[dict[str, Any]] | None = None,
) -> Path:
    """Write ``index.json`` atomically: frames and sha256 per shard, skipped inputs, truncated videos
    (``{"input", "claimed", "decoded"}``: kept with the frames that decoded), the config."""
    output_dir = Path(output_dir)
    ordered = sorted(shards, key=lambda s: s.index)
    index = {
        "format": "r900ssl-frames/1",
        "pattern": SHARD_PATTERN,
        "total_frames": sum(s.frames for s in ordered),
        "shards": [
            {"name": s.name, "index": s.index, "frames": s.frames, "sha256": s.sha256, "bytes": s.bytes}
            for s in ordered
        ],
        "skipped": list(skipped or []),
        "truncated": list(truncated or []),
        "config": dict(config or {}),
    }
    path = output_dir / INDEX_NAME
    atomic_write_json(path, index)
    return path


def read_index(output_dir: str | os.PathLike) -> dict[str, Any]:
    path = Path(output_dir) / INDEX_NAME
    if not path.is_file():
        raise DataError(f"shard index {str(path)!r} does not exist")
    with open(path) as f:
        return json.load(f)
