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
import os
import random
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch.utils.data import DataLoader, IterableDataset, get_worker_info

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


def decode_jpeg_rgb(data: bytes) -> np.ndarray | None:
    """JPEG bytes -> (H, W, 3) uint8 RGB with OpenCV (``None`` when the bytes do not decode)."""
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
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


def _iter_tar_members(f: io.BufferedReader) -> Iterator[tuple[str, bytes]]:
    """``(name, data)`` of the regular files of a tar stream (USTAR, GNU long names, pax paths).

    A direct reader instead of ``tarfile``: it is several times faster per member, checks every
    header's checksum, and requires the end-of-archive marker, so a file cut anywhere is an error
    rather than a silently shorter shard."""
    long_name: str | None = None
    while True:
        header = f.read(_BLOCK)
        if len(header) < _BLOCK:
            raise TarFormatError("unexpected end of file (no end-of-archive marker)")
        if header == _ZERO_BLOCK:
            return
        stored = _octal(header[148:156])
        if stored != sum(header[:148]) + 256 + sum(header[156:]):  # the checksum field counts as spaces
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
            long_name = data.rstrip(b"\0").decode("utf-8", "replace")
            continue
        if kind == b"x":  # pax extended header: only the path matters here
            for record in data.split(b"\n"):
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


def iter_tar_samples(path: str) -> Iterator[dict[str, Any] | Exception]:
    """Stream the samples of one shard as ``{"__key__", "jpg", "json", "__shard__"}`` dicts.

    Members are grouped by key (the file name before the first dot, as webdataset does). A read
    error is yielded as a DataError (and ends the shard) so that the caller can count it."""
    current: dict[str, Any] | None = None
    try:
        with open(path, "rb", buffering=1 << 20) as f:
            for name, data in _iter_tar_members(f):
                key, _, ext = name.rpartition("/")[2].partition(".")
                if current is None or current["__key__"] != key:
                    if current is not None:
                        yield current
                    current = {"__key__": key, "__shard__": path}
                current[ext.lower()] = data
    except (TarFormatError, OSError, ValueError) as err:
        if current is not None:
            yield current
        after = current["__key__"] if current is not None else None
        yield DataError(f"shard {path!r} is unreadable after key {after!r}: {err}")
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


def _stream_seed(*parts: int) -> int:
    digest = hashlib.sha256(json.dumps(parts).encode()).digest()
    return int.from_bytes(digest[:8], "little")


class FrameStream(IterableDataset):
    """The per-worker pipeline (see the module docstring); yields ready batches."""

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

    def stream_shards(self, worker: int, num_workers: int, rng: random.Random) -> Iterator[str]:
        if self.resampled:
            while True:  # endless: each stream draws shards with its own seed
                yield rng.choice(self.shards)
        order = list(self.shards)
        if self.shuffle > 1:
            # Same permutation on every rank and worker (seed + epoch), then disjoint slices.
            random.Random(_stream_seed(self.seed, self.epoch)).shuffle(order)
        yield from order[self.rank :: self.world_size][worker::num_workers]

    def __iter__(self) -> Iterator[dict[str, Any]]:
        info = get_worker_info()
        worker, num_workers = (info.id, info.num_workers) if info is not None else (0, 1)
        seed = _stream_seed(self.seed, self.epoch, self.rank, worker)
        rng = random.Random(seed)
        if hasattr(self.view_transform, "seed"):
            self.view_transform.seed(seed)
        cv2.setNumThreads(1)
        corrupt = 0
        batch: list[tuple[Any, dict[str, Any]]] = []

        def samples() -> Iterator[dict[str, Any]]:
            nonlocal corrupt
            for shard in self.stream_shards(worker, num_workers, rng):
                for sample in iter_tar_samples(shard):
                    if isinstance(sample, Exception):
                        corrupt += 1
                        log.warning("skipping the rest of a shard: %s", sample)
                        continue
                    yield sample

        for sample in _shuffled(samples(), self.shuffle, rng):
            img = decode_jpeg_rgb(sample["jpg"]) if "jpg" in sample else None
            if img is None:
                corrupt += 1
                what = "has no jpg" if "jpg" not in sample else "has an undecodable jpg"
                log.warning("skipping sample %s of %s: it %s", sample["__key__"], sample["__shard__"], what)
                continue
            meta: dict[str, Any] = {"__key__": sample["__key__"]}
            if self.with_meta:
                try:
                    meta.update(json.loads(sample.get("json", b"{}")))
                except (ValueError, UnicodeDecodeError):
                    corrupt += 1
                    log.warning("skipping sample %s of %s: bad json", sample["__key__"], sample["__shard__"])
                    continue
            batch.append((self.view_transform(img), meta))
            if len(batch) == self.batch_size:
                yield self._collate(batch, corrupt, worker)
                batch, corrupt = [], 0
        if batch and not self.drop_last:
            yield self._collate(batch, corrupt, worker)
            corrupt = 0
        if corrupt:  # nothing left to carry the count: an empty batch that FrameLoader drops
            yield {"views": [], "key": [], "corrupt": corrupt, "stream": (self.rank, worker)}

    def _collate(self, batch: list[tuple[Any, dict[str, Any]]], corrupt: int, worker: int) -> dict[str, Any]:
        first = batch[0][0]
        if isinstance(first, (tuple, list)):
            views = [torch.stack([v[i] for v, _ in batch]) for i in range(len(first))]
        else:
            views = [torch.stack([v for v, _ in batch])]
        out: dict[str, Any] = {
            "views": views,
            "key": [m["__key__"] for _, m in batch],
            "corrupt": corrupt,
            "stream": (self.rank, worker),
        }
        if self.with_meta:
            out["meta"] = [{k: v for k, v in m.items() if k != "__key__"} for _, m in batch]
        return out


class FrameLoader:
    """Iterable of dict batches: ``views`` (list of uint8 ``(B, 3, S, S)`` tensors, one per view),
    ``key`` (sample keys), ``meta`` (with ``with_meta=True``), ``corrupt`` (samples skipped since the
    worker's previous batch). ``corrupt`` on the loader is the running total. Each ``iter()`` is a
    new epoch (a new shard/sample order); ``set_epoch`` sets it explicitly."""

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
        kwargs: dict[str, Any] = {}
        if self.num_workers > 0 and self.prefetch_factor is not None:
            kwargs["prefetch_factor"] = self.prefetch_factor
        loader = DataLoader(
            self.stream, batch_size=None, num_workers=self.num_workers, pin_memory=self.pin_memory, **kwargs
        )
        for batch in loader:
            self.corrupt += int(batch["corrupt"])
            if batch["views"]:
                yield batch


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
