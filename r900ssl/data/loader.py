"""Streaming frame loader over webdataset shards (``frames-%06d.tar``) for SSL pre-training.

Per DataLoader worker the pipeline is: shard list -> this rank's and this worker's shards (or an
endless random draw of shards, ``resampled=True``) -> tar samples -> shuffle buffer (raw JPEG
bytes, so the buffer is small) -> decode (OpenCV ``imdecode``: the fastest decoder measured here,
see docs/data.md) -> the caller's ``view_transform`` -> batches. A corrupt sample (undecodable
JPEG, a sample without its ``jpg``, a truncated or garbled tar file) is skipped, logged and
counted: ``FrameLoader.corrupt`` after (or during) iteration.

Without ``resampled``, every (rank, worker) stream needs at least one shard of its own; with fewer
shards than ranks x workers some streams would be empty and DDP would wait forever for them, so
:func:`make_frame_loader` raises a DataError naming the counts instead.

>>> from r900ssl.data.views import build_views
>>> cpu, augment = build_views("moco_v3")                                       # doctest: +SKIP
>>> loader = make_frame_loader("shards/frames-{000000..000127}.tar", cpu, batch_size=256,
...                            num_workers=8, resampled=True)                    # doctest: +SKIP
>>> for batch in loader:                                                         # doctest: +SKIP
...     views = augment([v.cuda(non_blocking=True) for v in batch["views"]])
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import mmap
import os
import random
import weakref
import zlib
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch.utils.data import DataLoader, IterableDataset, get_worker_info

from r900ssl.data.shards import keep_frame_buffers
from r900ssl.engine import dist
from r900ssl.errors import ConfigError, DataError

log = logging.getLogger(__name__)


def expand_shards(shards: str | os.PathLike | Sequence[str | os.PathLike]) -> list[str]:
    """A brace pattern (``frames-{000000..000009}.tar``), a directory, a file, or a list of these ->
    sorted existing shard paths. Missing shards are a DataError naming the first one."""
    import webdataset as wds

    items = [shards] if isinstance(shards, (str, os.PathLike)) else list(shards)
    out: list[str] = []
    for item in items:
        item = str(item)
        if os.path.isdir(item):
            found = sorted(str(p) for p in Path(item).glob("frames-*.tar"))
            if not found:
                raise DataError(f"shard directory {item!r} holds no frames-*.tar shards")
            out.extend(found)
        else:
            out.extend(wds.shardlists.expand_urls(item))
    if not out:
        raise DataError(f"shard list {shards!r} is empty, expected frames-*.tar files or a brace pattern")
    missing = [p for p in out if "://" not in p and not os.path.isfile(p)]
    if missing:
        raise DataError(f"shard {missing[0]!r} does not exist ({len(missing)} of {len(out)} shards missing)")
    return out


# OpenCV >= 4.10 lets libjpeg write RGB directly (the same pixels as BGR + cvtColor, one pass less)
_IMREAD_RGB = getattr(cv2, "IMREAD_COLOR_RGB", None)


def decode_jpeg_rgb(data: bytes | memoryview) -> np.ndarray | None:
    """JPEG bytes (any bytes-like object) -> (H, W, 3) uint8 RGB with OpenCV (``None`` when the
    bytes do not decode)."""
    buf = np.frombuffer(data, np.uint8)
    if _IMREAD_RGB is not None:
        return cv2.imdecode(buf, _IMREAD_RGB)
    img = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    if img is None:
        return None
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


_BLOCK = 512
_ZERO_BLOCK = bytes(_BLOCK)


class TarFormatError(Exception):
    """A shard that is not a well-formed tar file (bad header checksum, cut short)."""


def _octal(field: bytes) -> int:
    if field[:1] and field[0] & 0x80:  # GNU base-256 for sizes >= 8 GiB
        return int.from_bytes(field[1:], "big")
    text = field.rstrip(b"\0 ").lstrip(b" ")
    return int(text, 8) if text else 0


def _header_sum(header: bytes) -> int:
    """The sum of a 512-byte header's bytes (unsigned). Adler-32's low half is 1 + the byte sum modulo
    65521, which is the exact sum for 256 bytes (at most 65,280): two C calls instead of a Python
    loop over 512 bytes, which cost two thirds of reading a sample's two members."""
    return (zlib.adler32(header[:256]) & 0xFFFF) + (zlib.adler32(header[256:]) & 0xFFFF) - 2


class _MappedShard:
    """A shard read through a read-only memory map, with the file-like ``read``/``tell`` that
    :func:`_iter_tar_members` uses: ``read`` returns memoryviews of the mapped file (the page cache)
    instead of copies, so a member's bytes are never copied into the shuffle buffer, only decoded
    from where they lie. Each view keeps the map (and its file descriptor) alive. Every
    RELEASE_BYTES read, :func:`_release_maps`."""

    def __init__(self, mapped: mmap.mmap):
        self.view = memoryview(mapped)
        self.size = len(mapped)
        self.pos = 0
        self.released = 0  # where reading was at the last release

    def read(self, n: int) -> memoryview:
        start = self.pos
        self.pos = min(start + n, self.size)
        if start - self.released >= RELEASE_BYTES:
            self.released = start
            _release_maps()
        return self.view[start : self.pos]

    def tell(self) -> int:
        return self.pos


# The live maps of this process: past MAX_MAPPED_SHARDS (a shuffle buffer over many tiny shards keeps
# each one mapped, with a file descriptor, until its last sample leaves) shards are read by copy.
MAX_MAPPED_SHARDS = 64
_MAPPED: weakref.WeakSet = weakref.WeakSet()
RELEASE_BYTES = 8 << 20
_DONTNEED = getattr(mmap, "MADV_DONTNEED", None)


def _release_maps() -> None:
    """Take the pages of every live map out of this process's page tables (``MADV_DONTNEED``).

    A map stays valid: a page read again is mapped in again from the page cache (a minor fault), as
    when a held sample is decoded. Without this, every page of a shard that was read (its headers)
    or decoded would stay in the resident set as long as any of its samples is held; with it, the
    maps add the pages read and decoded since the last release: about RELEASE_BYTES of tar plus
    the decoded samples of that stretch (tens of MB), as the copied JPEGs of a shuffle buffer did."""
    if _DONTNEED is None:
        return
    for mapped in list(_MAPPED):
        mapped.madvise(_DONTNEED)


def _map_shard(f: io.BufferedReader) -> _MappedShard | None:
    """``f`` (an open shard) memory-mapped for reading, or ``None`` where it cannot be (an empty file,
    a file system without mmap) or this process already holds MAX_MAPPED_SHARDS maps."""
    if len(_MAPPED) >= MAX_MAPPED_SHARDS:
        return None
    try:
        mapped = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
    except (OSError, ValueError):
        return None
    if hasattr(mapped, "madvise") and hasattr(mmap, "MADV_SEQUENTIAL"):
        mapped.madvise(mmap.MADV_SEQUENTIAL)  # read ahead as read() would, for shards not yet cached
    _MAPPED.add(mapped)
    return _MappedShard(mapped)


def _iter_tar_members(f: io.BufferedReader | _MappedShard) -> Iterator[tuple[str, bytes | memoryview]]:
    """``(name, data)`` of the regular files of a tar stream (USTAR, GNU long names, pax paths);
    ``data`` is bytes from a file, a memoryview from a :class:`_MappedShard`.

    A direct reader instead of ``tarfile``: it is several times faster per member, checks every
    header's checksum, and requires the end-of-archive marker, so a file cut anywhere is an error
    rather than a silently shorter shard."""
    long_name: str | None = None
    while True:
        header = bytes(f.read(_BLOCK))  # no copy from a file (bytes of bytes is the same object)
        if len(header) < _BLOCK:
            raise TarFormatError("unexpected end of file (no end-of-archive marker)")
        if header == _ZERO_BLOCK:
            return
        try:
            stored = _octal(header[148:156])
        except ValueError:
            stored = -1  # not even an octal number where the checksum belongs
        if stored != _header_sum(header) - sum(header[148:156]) + 256:  # the checksum field counts as spaces
            raise TarFormatError(f"bad tar header checksum at byte {f.tell() - _BLOCK}")
        size = _octal(header[124:136])
        kind = header[156:157]
        data = f.read(size)
        if len(data) < size:
            raise TarFormatError("unexpected end of file inside a member")
        pad = (-size) % _BLOCK
        if pad and len(f.read(pad)) < pad:
            raise TarFormatError("unexpected end of file inside a member")
        if kind == b"L":  # GNU long name for the next member
            long_name = bytes(data).rstrip(b"\0").decode("utf-8", "replace")
            continue
        if kind == b"x":  # pax extended header: only the path matters here
            for record in bytes(data).split(b"\n"):
                _, _, kv = record.partition(b" ")
                if kv.startswith(b"path="):
                    long_name = kv[5:].decode("utf-8", "replace")
            continue
        if kind not in (b"0", b"\0", b"7"):
            long_name = None
            continue
        if long_name is not None:
            name, long_name = long_name, None
        else:
            name = header[:100].split(b"\0", 1)[0].decode("utf-8", "replace")
            if header[257:262] == b"ustar" and header[345] != 0:
                name = header[345:500].split(b"\0", 1)[0].decode("utf-8", "replace") + "/" + name
        yield name, data


class ShardReadError(DataError):
    """A shard that cannot be read (to its end); ``reason`` is the short cause for summaries."""

    def __init__(self, shard: str, after: str | None, reason: str):
        super().__init__(f"shard {shard!r} is unreadable after key {after!r}: {reason}")
        self.shard = shard
        self.reason = reason


def _short_reason(path: str, err: Exception) -> str:
    try:
        if os.path.getsize(path) == 0:
            return "empty"
    except OSError:
        pass
    text = str(err)
    if text.startswith("bad tar header checksum at byte 0"):
        return "not a tar file"
    return text


# Members handed on as they were read (memoryviews of a mapped shard); the others become bytes.
_VIEW_MEMBERS = frozenset({"jpg"})


def iter_tar_samples(path: str) -> Iterator[dict[str, Any] | Exception]:
    """Stream the samples of one shard as ``{"__key__", "jpg", "json", "__shard__"}`` dicts.

    Members are grouped by key (the file name before the first dot, as webdataset does). The shard
    is memory-mapped where it can be (see :func:`_map_shard`): then ``jpg`` is a read-only
    memoryview of the file, not a copy (the other members are bytes). A shard must not be cut
    short while a sample of it is still held: reading a truncated map faults (SIGBUS); the
    writers here only ever rename complete shards into place. A read error is yielded as a
    :class:`ShardReadError` (and ends the shard) so that the caller can count it."""
    current: dict[str, Any] | None = None
    try:
        with open(path, "rb", buffering=1 << 20) as f:
            for name, data in _iter_tar_members(_map_shard(f) or f):
                key, _, ext = name.rpartition("/")[2].partition(".")
                ext = ext.lower()
                if current is None or current["__key__"] != key:
                    if current is not None:
                        yield current
                    current = {"__key__": key, "__shard__": path}
                current[ext] = data if ext in _VIEW_MEMBERS else bytes(data)
    except (TarFormatError, OSError, ValueError) as err:
        if current is not None:
            yield current
        after = current["__key__"] if current is not None else None
        yield ShardReadError(path, after, _short_reason(path, err))
        return
    if current is not None:
        yield current


def _shuffled(items: Iterator[Any], bufsize: int, rng: random.Random) -> Iterator[Any]:
    """Reservoir shuffle: keep ``bufsize`` items, emit a random one for each new item."""
    if bufsize <= 1:
        yield from items
        return
    buf: list[Any] = []
    for item in items:
        if len(buf) < bufsize:
            buf.append(item)
            continue
        j = rng.randrange(len(buf))
        buf[j], item = item, buf[j]
        yield item
    rng.shuffle(buf)
    yield from buf


def _stream_seed(*parts: Any) -> int:
    digest = hashlib.sha256(json.dumps(parts).encode()).digest()
    return int.from_bytes(digest[:8], "little")


def _looks_like_jpeg(data: Any) -> bool:
    """Start and end markers of a JPEG: the check that needs no decoding (used when skipping ahead)."""
    if not isinstance(data, (bytes, memoryview)) or data[:2] != b"\xff\xd8":
        return False
    # some writers pad with zeros
    return data[-2:] == b"\xff\xd9" or bytes(data).rstrip(b"\0")[-2:] == b"\xff\xd9"


class _NoSamples(Exception):
    """A stream's pass over its shards gave no usable sample; the message is the one-line summary."""


class _Tally:
    """Per-stream bookkeeping: which shards gave usable samples, why the others failed, and warnings
    limited to one per shard (a stream over bad shards must not print a line per skipped sample)."""

    def __init__(self) -> None:
        self.failures: dict[str, str] = {}
        self.good: set[str] = set()
        self.warned: set[str] = set()
        self.corrupt = 0

    def warn_once(self, shard: str, message: str, *args: Any) -> None:
        if shard not in self.warned:
            self.warned.add(shard)
            log.warning(message + " (further skips in this shard are only counted)", *args)

    def summary(self, shards: Sequence[str]) -> str:
        names = [f"{os.path.basename(s)}: {self.failures.get(s, 'no usable sample')}" for s in shards]
        shown = "; ".join(names[:8]) + (f"; ... {len(names) - 8} more" if len(names) > 8 else "")
        return f"0 samples from {len(shards)} shard{'s' if len(shards) != 1 else ''}: {shown}"


class FrameStream(IterableDataset):
    """The per-worker pipeline (see the module docstring); yields ready batches.

    Each (rank, worker) stream is a pure function of ``(seed, epoch, rank, worker)``: its shard
    order or shard draws, its shuffle buffer and the view randomness of its ``b``-th batch (the view
    transform is reseeded per batch). ``start`` (a global batch position of this rank) makes the
    stream begin there: each stream skips the batches it made before ``start`` without decoding
    them, and DataLoader worker ``i`` plays stream ``(i + start) % workers`` so that the
    round-robin order of the workers' batches continues where it stopped. With ``endless`` the
    stream runs over epoch after epoch (``epoch``, ``epoch + 1``, ...) through one shuffle buffer.
    """

    def __init__(
        self,
        shards: list[str],
        view_transform: Callable[[np.ndarray], Any],
        batch_size: int,
        shuffle: int,
        resampled: bool,
        seed: int,
        rank: int,
        world_size: int,
        with_meta: bool,
        drop_last: bool,
    ):
        super().__init__()
        self.shards = shards
        self.view_transform = view_transform
        self.batch_size = batch_size
        self.shuffle = shuffle
        self.resampled = resampled
        self.seed = seed
        self.rank = rank
        self.world_size = world_size
        self.with_meta = with_meta
        self.drop_last = drop_last
        self.epoch = 0
        self.start = 0
        self.endless = False

    def epoch_shards(self, epoch: int, worker: int, num_workers: int) -> list[str]:
        order = list(self.shards)
        if self.shuffle > 1:
            # Same permutation on every rank and worker (seed + epoch), then disjoint slices.
            random.Random(_stream_seed(self.seed, epoch)).shuffle(order)
        return order[self.rank :: self.world_size][worker::num_workers]

    def _shard_samples(self, shard: str, tally: _Tally) -> Iterator[dict[str, Any]]:
        """The samples of one shard that pass the checks needing no decoding; the rest are counted."""
        for sample in iter_tar_samples(shard):
            if isinstance(sample, ShardReadError):
                tally.corrupt += 1
                tally.failures[shard] = sample.reason
                tally.warn_once(shard, "skipping the rest of a shard: %s", sample)
                continue
            if not _looks_like_jpeg(sample.get("jpg")):
                tally.corrupt += 1
                what = "has no jpg" if "jpg" not in sample else "has an undecodable jpg"
                tally.failures.setdefault(
                    shard, f"samples without a decodable jpg (e.g. {sample['__key__']})"
                )
                tally.warn_once(shard, "skipping sample %s of %s: it %s", sample["__key__"], shard, what)
                continue
            if self.with_meta:
                try:
                    sample["__meta__"] = json.loads(sample.get("json", b"{}"))
                except (ValueError, UnicodeDecodeError):
                    tally.corrupt += 1
                    tally.failures.setdefault(shard, f"samples with bad json (e.g. {sample['__key__']})")
                    tally.warn_once(shard, "skipping sample %s of %s: bad json", sample["__key__"], shard)
                    continue
            tally.good.add(shard)
            yield sample

    def _samples(self, worker: int, num_workers: int, tally: _Tally) -> Iterator[dict[str, Any]]:
        if self.resampled:
            rng = random.Random(_stream_seed(self.seed, self.epoch, self.rank, worker, "shards"))
            fruitless = 0  # consecutive draws without a usable sample
            while True:  # endless: each stream draws shards with its own seed
                shard = rng.choice(self.shards)
                before = len(tally.good)
                for sample in self._shard_samples(shard, tally):
                    fruitless = 0
                    yield sample
                if shard not in tally.good and len(tally.good) == before:
                    fruitless += 1
                if fruitless >= len(self.shards) and not tally.good:
                    # As many bad draws as shards: look at every shard once (its first sample only)
                    # instead of drawing forever from a list that may hold nothing usable.
                    for other in self.shards:
                        if other not in tally.failures:
                            next(self._shard_samples(other, tally), None)
                    if not tally.good:
                        raise _NoSamples(tally.summary(self.shards))
                    fruitless = 0
        epoch = self.epoch
        while True:
            shards = self.epoch_shards(epoch, worker, num_workers)
            produced = False
            for shard in shards:
                for sample in self._shard_samples(shard, tally):
                    produced = True
                    yield sample
            if not produced:
                raise _NoSamples(tally.summary(shards))
            if not self.endless:
                return
            epoch += 1

    def __iter__(self) -> Iterator[dict[str, Any]]:
        info = get_worker_info()
        loader_worker, num_workers = (info.id, info.num_workers) if info is not None else (0, 1)
        worker = (loader_worker + self.start) % num_workers
        # batches of this stream made before the global position ``start`` (global batch g came from
        # stream g % num_workers as its (g // num_workers)-th batch)
        skip = max(0, -(-(self.start - worker) // num_workers))
        rng = random.Random(_stream_seed(self.seed, self.epoch, self.rank, worker))
        cv2.setNumThreads(1)
        keep_frame_buffers()
        tally = _Tally()
        batch: list[tuple[Any, dict[str, Any]]] = []
        # A view transform with ``write_views`` (MultiView) writes each sample's views straight into
        # the batch's uint8 (B, 3, S, S) arrays, which become the batch tensors without a copy.
        into = self.view_transform if hasattr(self.view_transform, "write_views") else None
        planes: list[np.ndarray] | None = None
        index = 0  # this stream's batch number
        reported = 0

        def delta() -> int:
            nonlocal reported
            out, reported = tally.corrupt - reported, tally.corrupt
            return out

        def reseed() -> None:
            if hasattr(self.view_transform, "seed"):
                self.view_transform.seed(_stream_seed(self.seed, self.epoch, self.rank, worker, index))

        try:
            samples = _shuffled(self._samples(worker, num_workers, tally), self.shuffle, rng)
            while index < skip:  # skip ahead: the same samples, neither decoded nor transformed
                if sum(1 for _ in zip(range(self.batch_size), samples)) < self.batch_size:
                    return
                index += 1
            delta()  # samples skipped before ``start`` were counted by the run that made those batches
            reseed()
            for sample in samples:
                img = decode_jpeg_rgb(sample["jpg"])
                if img is None:
                    tally.corrupt += 1
                    tally.warn_once(
                        sample["__shard__"],
                        "skipping sample %s of %s: it has an undecodable jpg",
                        sample["__key__"],
                        sample["__shard__"],
                    )
                    continue
                meta: dict[str, Any] = {"__key__": sample["__key__"]}
                if self.with_meta:
                    meta.update(sample["__meta__"])
                if into is not None:
                    if planes is None:
                        planes = [np.empty((self.batch_size, 3, s, s), np.uint8) for s in into.sizes]
                    into.write_views(img, [p[len(batch)] for p in planes])
                    batch.append((None, meta))
                else:
                    batch.append((self.view_transform(img), meta))
                if len(batch) == self.batch_size:
                    yield self._collate(batch, delta(), worker, planes)
                    batch, planes = [], None
                    index += 1
                    reseed()
        except _NoSamples as err:
            yield {"error": f"{err} (rank {self.rank}, stream {worker})" if self.world_size > 1 else str(err)}
            return
        if batch and not self.drop_last:
            yield self._collate(batch, delta(), worker, planes)
        corrupt = delta()
        if corrupt:  # nothing left to carry the count: an empty batch that FrameLoader drops
            yield {
                "views": [],
                "key": [],
                "corrupt": corrupt,
                "skipped_samples": corrupt,
                "stream": (self.rank, worker),
            }

    def _collate(
        self,
        batch: list[tuple[Any, dict[str, Any]]],
        corrupt: int,
        worker: int,
        planes: list[np.ndarray] | None = None,
    ) -> dict[str, Any]:
        first = batch[0][0]
        if planes is not None:
            views = [torch.from_numpy(p[: len(batch)]) for p in planes]
        elif isinstance(first, (tuple, list)):
            views = [torch.stack([v[i] for v, _ in batch]) for i in range(len(first))]
        else:
            views = [torch.stack([v for v, _ in batch])]
        out: dict[str, Any] = {
            "views": views,
            "key": [m["__key__"] for _, m in batch],
            "corrupt": corrupt,
            "skipped_samples": corrupt,
            "stream": (self.rank, worker),
        }
        if self.with_meta:
            out["meta"] = [{k: v for k, v in m.items() if k != "__key__"} for _, m in batch]
        return out


class FrameLoader:
    """Iterable of dict batches: ``views`` (list of uint8 ``(B, 3, S, S)`` tensors, one per view),
    ``key`` (sample keys), ``meta`` (with ``with_meta=True``), ``corrupt`` and its synonym
    ``skipped_samples`` (samples skipped since the worker's previous batch). ``corrupt`` on the
    loader is the running total. Each ``iter()`` is a new epoch (a new shard/sample order);
    ``set_epoch`` sets it explicitly. ``batches(position)`` is the endless, resumable form.

    A stream whose shards give no usable sample at all ends the iteration with one DataError line
    (``0 samples from 2 shards: frames-000000.tar: not a tar file; frames-000001.tar: empty``)."""

    def __init__(self, stream: FrameStream, num_workers: int, pin_memory: bool, prefetch_factor: int | None):
        self.stream = stream
        self.num_workers = num_workers
        self.pin_memory = pin_memory
        self.prefetch_factor = prefetch_factor
        self.corrupt = 0
        self._next_epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self._next_epoch = epoch

    def __iter__(self) -> Iterator[dict[str, Any]]:
        self.stream.epoch = self._next_epoch
        self._next_epoch += 1
        self.stream.start, self.stream.endless = 0, False
        return self._run()

    def batches(self, position: int = 0) -> Iterator[dict[str, Any]]:
        """Endless batches of epoch 0 onwards, starting at this rank's global batch ``position``:
        the batches an uninterrupted iteration would give from there (exact unless a skipped-over
        sample has intact JPEG markers but does not decode). Corrupt samples before ``position`` are
        not counted again."""
        if isinstance(position, bool) or not isinstance(position, int) or position < 0:
            raise ConfigError(f"position={position!r}, expected a non-negative integer")
        self.stream.epoch, self.stream.start, self.stream.endless = 0, position, True
        return self._run()

    def _run(self) -> Iterator[dict[str, Any]]:
        kwargs: dict[str, Any] = {}
        if self.num_workers > 0 and self.prefetch_factor is not None:
            kwargs["prefetch_factor"] = self.prefetch_factor
        if self.num_workers > 0:
            kwargs["worker_init_fn"] = ignore_sigint
        loader = DataLoader(
            self.stream, batch_size=None, num_workers=self.num_workers, pin_memory=self.pin_memory, **kwargs
        )
        for batch in loader:
            if "error" in batch:
                raise DataError(batch["error"])
            self.corrupt += int(batch["corrupt"])
            if batch["views"]:
                yield batch


def ignore_sigint(_worker_id: int) -> None:
    """DataLoader ``worker_init_fn``: Ctrl-C reaches the whole process group, workers too; they ignore it,
    so the main process (whose trainer saves and stops on SIGINT) does not see its workers die mid-batch."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def make_frame_loader(
    shards: str | os.PathLike | Sequence[str | os.PathLike],
    view_transform: Callable[[np.ndarray], Any],
    batch_size: int,
    *,
    shuffle: int = 1000,
    num_workers: int = 0,
    resampled: bool = False,
    seed: int = 0,
    rank: int | None = None,
    world_size: int | None = None,
    with_meta: bool = False,
    drop_last: bool = False,
    pin_memory: bool = False,
    prefetch_factor: int | None = None,
) -> FrameLoader:
    """A :class:`FrameLoader` over ``shards`` (brace pattern, directory, file or list).

    ``view_transform(img_uint8_HWC_RGB)`` returns a tensor (one view) or a tuple of tensors (one per
    view), e.g. the CPU part of :func:`r900ssl.data.views.build_views`. ``shuffle`` is the sample
    buffer size (<= 1: no shuffling, shards in order). ``rank``/``world_size`` default to
    torch.distributed's. ``resampled=True`` gives endless streams that draw shards at random.
    """
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise ConfigError(f"batch_size={batch_size!r}, expected a positive integer")
    if isinstance(num_workers, bool) or not isinstance(num_workers, int) or num_workers < 0:
        raise ConfigError(f"num_workers={num_workers!r}, expected a non-negative integer")
    if not callable(view_transform):
        raise ConfigError(f"view_transform {view_transform!r} is not callable")
    rank = dist.rank() if rank is None else rank
    world_size = dist.world_size() if world_size is None else world_size
    if not 0 <= rank < world_size:
        raise ConfigError(f"rank={rank} with world_size={world_size}, expected 0 <= rank < world_size")
    paths = expand_shards(shards)
    streams = world_size * max(1, num_workers)
    if not resampled and len(paths) < streams:
        raise DataError(
            f"{len(paths)} shards for {world_size} ranks x {max(1, num_workers)} workers = {streams} streams: "
            "each stream needs at least one shard (write smaller shards, use fewer workers, or resampled=true)"
        )
    if not resampled and world_size > 1 and len(paths) % world_size:
        # Ranks that get one shard fewer run out of batches first; DDP then waits for them.
        log.warning(
            "%d shards do not split evenly over %d ranks: ranks may see different numbers of batches; "
            "use resampled=true (or a multiple of %d shards) for DDP training",
            len(paths),
            world_size,
            world_size,
        )
    stream = FrameStream(
        paths,
        view_transform,
        batch_size,
        int(shuffle),
        resampled,
        seed,
        rank,
        world_size,
        with_meta,
        drop_last,
    )
    return FrameLoader(stream, num_workers, pin_memory, prefetch_factor)
