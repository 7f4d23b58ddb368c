"""The sharding pipeline: sources -> resized JPEG frames -> ``frames-%06d.tar`` shards + ``index.json``.

How it stays deterministic and resumable:

1. **Plan.** Inputs are discovered in sorted order and each source's frame count is read from its
   header (videos), the directory (image folders) or the dataset shape (episodes). With the stride,
   source ``s`` owns the global slots ``[offset_s, offset_s + ceil(n_s / stride))`` and shard ``k``
   holds slots ``[k * F, (k + 1) * F)``. The plan depends only on the inputs and the settings, never
   on ``workers`` or on how often the run was interrupted, so shards come out byte-identical.
2. **Parts.** ``part=i/n`` takes the contiguous block of shards ``[i*K//n, (i+1)*K//n)``; every shard
   belongs to exactly one part, so SLURM array tasks never write the same file.
3. **Jobs.** A job is one source, restricted to this part's shards. A worker process decodes it
   (streaming, one frame in memory) and writes one *segment* per shard it touches under
   ``.r900ssl-shard/segments/``, then a job marker. A source that turns out corrupt is skipped as a
   whole (its slots stay empty, so the other shards do not move); a video that stops mid-stream
   keeps the frames that decoded (the slots of the missing ones stay empty) and is listed under
   ``truncated`` in the index. With ``strict`` a cut video is skipped as a whole instead (listed under
   ``skipped`` with both counts), and any other bad input stops the run.
4. **Assembly.** When every job touching shard ``k`` is done, its segments are concatenated into
   ``.frames-k.tar.partial``, fsynced, its sidecar ``.r900ssl-shard/done/frames-k.json`` (sha256,
   frames) is written atomically, and the partial is renamed to ``frames-k.tar``.
5. **Resume.** A shard whose final file exists and matches its sidecar is complete and is never
   opened for writing again; jobs with a marker are not rerun; everything else is redone.
6. **Index.** Each part writes ``.r900ssl-shard/index.part-i-of-n.json``; the part that finds all
   parts' files present merges them into ``index.json`` (or run ``merge_only=true`` later).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import math
import multiprocessing as mp
import os
import queue
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2

from r900ssl.data.shards import (
    HashingFile,
    ShardInfo,
    check_jpeg_quality,
    encode_jpeg_bgr,
    keep_frame_buffers,
    sample_key,
    sample_parts,
    sha256_file,
    shard_name,
    tar_trailer,
    write_index,
)
from r900ssl.data.sources import CorruptInput, Skipped, Source, discover, iter_frames, truncation_reason
from r900ssl.errors import ConfigError, DataError
from r900ssl.io import atomic_write_json, replace_durably

log = logging.getLogger(__name__)

STATE_DIR = ".r900ssl-shard"


@dataclass(frozen=True)
class ShardSettings:
    """Everything that determines the bytes of the shards (``workers`` and ``part`` do not)."""

    stride: int = 1
    resize: int | None = 256
    jpeg_quality: int = 90
    frames_per_shard: int = 10000
    camera: str = "top"

    def __post_init__(self) -> None:
        for name in ("stride", "frames_per_shard"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"{name}={value!r}, expected a positive integer")
        if self.resize is not None and (
            isinstance(self.resize, bool) or not isinstance(self.resize, int) or self.resize < 8
        ):
            raise ConfigError(f"resize={self.resize!r}, expected the short side in pixels (>= 8) or null")
        check_jpeg_quality(self.jpeg_quality)


def parse_part(part: str | Sequence[int]) -> tuple[int, int]:
    """``"i/n"`` -> ``(i, n)`` with ``0 <= i < n``."""
    try:
        if isinstance(part, str):
            i_text, n_text = part.split("/")
            i, n = int(i_text), int(n_text)
        else:
            i, n = (int(v) for v in part)
    except (ValueError, TypeError):
        raise ConfigError(f"part={part!r}, expected 'i/n' with 0 <= i < n, e.g. 0/4") from None
    if not 0 <= i < n:
        raise ConfigError(f"part={part!r}, expected 'i/n' with 0 <= i < n, e.g. 0/4")
    return i, n


@dataclass
class Plan:
    sources: list[Source]
    skipped: list[Skipped]  # inputs whose header could not be read
    settings: ShardSettings
    strict: bool = False  # a cut video is skipped whole: the shards' bytes depend on it

    def __post_init__(self) -> None:
        self.kept = [math.ceil(s.frames / self.settings.stride) for s in self.sources]
        self.offsets = []
        total = 0
        for k in self.kept:
            self.offsets.append(total)
            total += k
        self.total_slots = total
        self.num_shards = math.ceil(total / self.settings.frames_per_shard)

    @property
    def plan_id(self) -> str:
        """Fingerprint of the inputs and settings; a resumed run must have the same one."""
        blob = json.dumps(
            {
                "settings": self.settings.__dict__,
                "sources": [(s.kind, s.label, s.episode, s.frames, s.bytes) for s in self.sources],
                "skipped": [(k.input, k.reason) for k in self.skipped],
                # only when set, so that the plans of outputs made before strict mattered stay the same
                **({"strict": True} if self.strict else {}),
            },
            sort_keys=True,
        )
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def shard_slots(self, k: int) -> tuple[int, int]:
        f = self.settings.frames_per_shard
        return k * f, min((k + 1) * f, self.total_slots)

    def part_shards(self, i: int, n: int) -> range:
        return range(i * self.num_shards // n, (i + 1) * self.num_shards // n)

    def sources_of_shard(self, k: int) -> list[int]:
        lo, hi = self.shard_slots(k)
        return [
            s
            for s, (off, kept) in enumerate(zip(self.offsets, self.kept))
            if kept and off < hi and off + kept > lo
        ]

    def shards_of_source(self, s: int) -> range:
        f = self.settings.frames_per_shard
        if not self.kept[s]:
            return range(0)
        return range(self.offsets[s] // f, (self.offsets[s] + self.kept[s] - 1) // f + 1)


def make_plan(inputs: Any, settings: ShardSettings, strict: bool = False) -> Plan:
    sources, skipped = discover(inputs, camera=settings.camera)
    if strict and skipped:
        raise DataError(f"input {skipped[0].input!r}: {skipped[0].reason} (strict=true)")
    for s in skipped:
        log.warning("skipping %s: %s", s.input, s.reason)
    if not sources:
        raise DataError(f"input {inputs!r} holds no readable frames ({len(skipped)} inputs skipped)")
    return Plan(sources, skipped, settings, strict)


# ----------------------------------------------------------------------------------------------
# jobs (run in worker processes)


@dataclass(frozen=True)
class Job:
    source_index: int
    source: Source
    offset: int  # global slot of the source's first kept frame
    shards: tuple[int, ...]  # this part's shards the source touches
    marker: str  # path of the job marker written when done
    segments_dir: str
    settings: ShardSettings
    strict: bool
    threads: int | None


def _segment_path(segments_dir: str | Path, shard: int, source_index: int) -> Path:
    return Path(segments_dir) / f"{shard:06d}-{source_index:06d}.seg"


_progress: Any = None  # a multiprocessing queue in worker processes, set by the pool initializer


def _init_worker(progress: Any) -> None:
    global _progress
    _progress = progress
    cv2.setNumThreads(1)  # one process per core: OpenCV's own thread pool would oversubscribe


def run_job(job: Job, report: Callable[[int], None] | None = None) -> dict[str, Any]:
    """Decode one source into its segments; return the job marker (also written to disk)."""
    report = report or (lambda n: _progress.put(n) if _progress is not None else None)
    keep_frame_buffers()
    st = job.settings
    f = st.frames_per_shard
    first_shard = job.shards[0]
    lo_slot = first_shard * f - job.offset
    hi_slot = (job.shards[-1] + 1) * f - job.offset
    # Source frame i is kept iff i % stride == 0; its slot is offset + i // stride.
    n_kept = math.ceil(job.source.frames / st.stride)
    slots = range(max(0, lo_slot), min(n_kept, hi_slot))
    wanted = [slot * st.stride for slot in slots]
    files: dict[int, HashingFile] = {}
    counts: dict[int, int] = {}
    image_skips: list[Skipped] = []
    video: dict[str, Any] = {}
    pending = 0
    episode = job.source.episode if job.source.episode is not None else Path(job.source.label).stem
    try:
        for frame_index, bgr, timestamp in iter_frames(
            job.source, wanted, image_skips, job.threads, resize=st.resize, status=video
        ):
            gslot = job.offset + frame_index // st.stride
            shard, slot = divmod(gslot, f)
            if shard not in files:
                files[shard] = HashingFile(
                    _segment_path(job.segments_dir, shard, job.source_index).with_suffix(".partial")
                )
                counts[shard] = 0
            meta = {
                "source": job.source.label,
                "episode": episode,
                "frame": frame_index,
                "timestamp": None if timestamp is None else round(timestamp, 6),
                "camera": job.source.camera,
            }
            jpeg = encode_jpeg_bgr(bgr, st.jpeg_quality)
            files[shard].write_parts(sample_parts(sample_key(shard, slot), jpeg, meta))
            counts[shard] += 1
            pending += 1
            if pending >= 50:
                report(pending)
                pending = 0
        report(pending)
        status, reason = "ok", None
        if video.get("truncated") and job.strict:
            # a cut video is bad input, not a broken run: skipped whole, with both counts in the index
            for hf in files.values():
                hf.close(fsync=False)
                hf.path.unlink(missing_ok=True)
            files, counts = {}, {}
            status = "skipped"
            reason = f"truncated: decoded {video['decoded']} of {video['claimed']} frames (strict=true)"
        elif video.get("truncated"):
            reason = truncation_reason(job.source.label, video["claimed"], video["decoded"])
            status = "truncated"  # its decoded frames stay; the slots of the missing ones stay empty
    except CorruptInput as err:
        for hf in files.values():
            hf.close(fsync=False)
            hf.path.unlink(missing_ok=True)
        if job.strict:
            raise DataError(f"{err} (strict=true)") from None
        files, counts = {}, {}
        status, reason = "skipped", str(err)
    for shard, hf in files.items():
        hf.close()
        os.replace(hf.path, _segment_path(job.segments_dir, shard, job.source_index))
    if job.strict and image_skips:
        raise DataError(f"image {image_skips[0].input!r}: {image_skips[0].reason} (strict=true)")
    marker = {
        "source": job.source.label,
        "episode": job.source.episode,
        "status": status,
        "reason": reason,
        "frames": {str(k): v for k, v in sorted(counts.items())},
        "claimed": video.get("claimed"),
        "decoded": video.get("decoded"),
        "cut": bool(video.get("truncated")),
        "skipped_images": [s.to_dict() for s in image_skips],
    }
    atomic_write_json(job.marker, marker)
    return marker


# ----------------------------------------------------------------------------------------------
# the driver


class ShardingRun:
    """One ``python -m r900ssl.shard`` run (one part of it)."""

    def __init__(
        self,
        inputs: Any,
        output: str | os.PathLike,
        settings: ShardSettings,
        workers: int = 1,
        part: str = "0/1",
        strict: bool = False,
        verify: bool = True,
        config: dict[str, Any] | None = None,
        progress: bool | None = None,
    ):
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ConfigError(f"workers={workers!r}, expected a positive integer")
        self.inputs = inputs
        self.output = Path(output)
        self.settings = settings
        self.workers = workers
        self.part, self.num_parts = parse_part(part)
        self.strict = strict
        self.verify = verify
        self.config = dict(config or {})
        self.progress = progress
        self.state = self.output / STATE_DIR
        self.segments = self.state / "segments"
        self.done_dir = self.state / "done"
        self.jobs_dir = self.state / "jobs"

    # --- state ------------------------------------------------------------------------------
    def _prepare_state(self, plan: Plan) -> None:
        for d in (self.output, self.state, self.segments, self.done_dir, self.jobs_dir):
            d.mkdir(parents=True, exist_ok=True)
        plan_file = self.state / "plan.json"
        record = {
            "plan_id": plan.plan_id,
            "settings": plan.settings.__dict__,
            "num_shards": plan.num_shards,
            "total_slots": plan.total_slots,
        }
        if plan_file.exists():
            old = json.loads(plan_file.read_text())
            if old.get("plan_id") != plan.plan_id:
                raise DataError(
                    f"output {str(self.output)!r} holds shards of a different input or config "
                    f"(plan {old.get('plan_id')} != {plan.plan_id}); use a new output directory"
                )
        else:
            # Shards with a completion record belong to a part of this plan running at the same time
            # (it writes plan.json first, but may have got there between our check and this glob).
            stray = sorted(
                p.name
                for p in self.output.glob("frames-*.tar")
                if not (self.done_dir / f"{p.name}.json").exists()
            )
            if stray:
                raise DataError(
                    f"output {str(self.output)!r} already holds {stray[0]} not written by this tool's plan; use a new output directory"
                )
            atomic_write_json(plan_file, record)

    def _sidecar(self, k: int) -> Path:
        return self.done_dir / f"{shard_name(k)}.json"

    def _completed(self, plan: Plan, k: int) -> ShardInfo | None:
        final = self.output / shard_name(k)
        sidecar = self._sidecar(k)
        if not final.exists():
            return None
        if not sidecar.exists():
            raise DataError(
                f"shard {str(final)!r} exists but has no completion record; it was not written by this run, remove it"
            )
        info = json.loads(sidecar.read_text())
        if info.get("plan_id") != plan.plan_id:
            raise DataError(f"shard {str(final)!r} belongs to plan {info.get('plan_id')}, not {plan.plan_id}")
        size = final.stat().st_size
        if size != info["bytes"] or (self.verify and sha256_file(final) != info["sha256"]):
            raise DataError(
                f"shard {str(final)!r} does not match its completion record (sha256/size changed); "
                "it was modified after it was written, remove it to rebuild"
            )
        return ShardInfo(k, str(final), info["frames"], info["sha256"], info["bytes"])

    def _job_marker(self, s: int) -> Path:
        return self.jobs_dir / f"{s:06d}.p{self.part}-of-{self.num_parts}.json"

    # --- assembly ---------------------------------------------------------------------------
    def _assemble(self, plan: Plan, k: int) -> ShardInfo:
        final = self.output / shard_name(k)
        partial = self.output / f".{shard_name(k)}.partial"
        out = HashingFile(partial)
        frames = 0
        for s in plan.sources_of_shard(k):
            marker = json.loads(self._job_marker(s).read_text())
            frames += marker["frames"].get(str(k), 0)
            seg = _segment_path(self.segments, k, s)
            if seg.exists():
                with open(seg, "rb") as f:
                    while block := f.read(1 << 20):
                        out.write(block)
        out.write(tar_trailer(out.length))
        out.close()
        info = ShardInfo(k, str(final), frames, out.hexdigest(), out.length)
        # The sidecar goes first: a shard under its final name always has its record.
        atomic_write_json(self._sidecar(k), {**info.to_dict(), "plan_id": plan.plan_id, "path": final.name})
        replace_durably(partial, final)
        self._drop_segments(plan, k)
        return info

    def _drop_segments(self, plan: Plan, k: int) -> None:
        for s in plan.sources_of_shard(k):
            _segment_path(self.segments, k, s).unlink(missing_ok=True)

    # --- run --------------------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        plan = make_plan(self.inputs, self.settings, self.strict)
        self._prepare_state(plan)
        my_shards = list(plan.part_shards(self.part, self.num_parts))
        infos: dict[int, ShardInfo] = {}
        for k in my_shards:
            info = self._completed(plan, k)
            if info is not None:
                infos[k] = info
                self._drop_segments(plan, k)  # left over if killed right after the rename
        todo = [k for k in my_shards if k not in infos]
        todo_set = set(todo)
        # Sources touching an unfinished shard of this part, and their jobs not yet done.
        jobs: list[Job] = []
        waiting: dict[int, set[int]] = {k: set(plan.sources_of_shard(k)) for k in todo}
        mine = set(my_shards)
        for s, source in enumerate(plan.sources):
            shards = tuple(k for k in plan.shards_of_source(s) if k in mine)
            if not shards or not todo_set.intersection(shards):
                continue
            if self._job_marker(s).exists():
                for k in shards:
                    waiting.get(k, set()).discard(s)
                continue
            jobs.append(
                Job(
                    s,
                    source,
                    plan.offsets[s],
                    shards,
                    str(self._job_marker(s)),
                    str(self.segments),
                    plan.settings,
                    self.strict,
                    1 if self.workers > 1 else None,
                )
            )
        for k in [k for k in todo if not waiting[k]]:
            infos[k] = self._assemble(plan, k)
            del waiting[k]

        planned = sum(
            min(plan.shard_slots(k)[1], plan.total_slots) - plan.shard_slots(k)[0] for k in my_shards
        )
        already = planned - sum(self._job_frames(plan, j) for j in jobs)
        from tqdm import tqdm

        bar = tqdm(
            total=planned,
            initial=already,
            unit="frame",
            desc=f"shard part {self.part}/{self.num_parts}",
            disable=None if self.progress is None else not self.progress,
            smoothing=0.1,
        )
        t0 = time.time()
        try:
            for job, marker in self._execute(jobs, bar):
                if marker["status"] == "skipped":
                    log.warning("skipping %s: %s", job.source.label, marker["reason"])
                elif marker["status"] == "truncated":
                    log.warning("keeping the decoded frames of %s", marker["reason"])
                for s in marker["skipped_images"]:
                    log.warning("skipping %s: %s", s["input"], s["reason"])
                for k in job.shards:
                    if k in waiting:
                        waiting[k].discard(job.source_index)
                        if not waiting[k]:
                            infos[k] = self._assemble(plan, k)
                            del waiting[k]
        finally:
            bar.close()
        assert not waiting, f"shards never assembled: {sorted(waiting)}"
        elapsed = time.time() - t0
        return self._write_indexes(plan, infos, elapsed)

    @staticmethod
    def _job_frames(plan: Plan, job: Job) -> int:
        f = plan.settings.frames_per_shard
        lo = max(job.offset, job.shards[0] * f)
        hi = min(job.offset + plan.kept[job.source_index], (job.shards[-1] + 1) * f)
        return max(0, hi - lo)

    def _execute(self, jobs: list[Job], bar: Any):
        """Run jobs (in this process for workers=1, else in a process pool); yield each when done."""
        if not jobs:
            return
        if self.workers == 1:
            for job in jobs:
                yield job, run_job(job, report=bar.update)
            return
        ctx = mp.get_context("spawn")  # fork after OpenCV/FFmpeg threads started can deadlock
        progress = ctx.Queue()
        with ctx.Pool(self.workers, initializer=_init_worker, initargs=(progress,)) as pool:
            results = {pool.apply_async(run_job, (job,)): job for job in jobs}
            try:
                while results:
                    with contextlib.suppress(queue.Empty):
                        while True:
                            bar.update(progress.get(timeout=0.05))
                    for res in [r for r in results if r.ready()]:
                        job = results.pop(res)
                        yield job, res.get()  # get() re-raises a worker's DataError here
                with contextlib.suppress(queue.Empty):
                    while True:  # the last progress messages
                        bar.update(progress.get(timeout=0.1))
            except BaseException:
                pool.terminate()
                raise

    def _write_indexes(self, plan: Plan, infos: dict[int, ShardInfo], elapsed: float) -> dict[str, Any]:
        skipped = [s.to_dict() for s in plan.skipped]
        truncated = []
        for s in range(len(plan.sources)):
            marker_path = self._job_marker(s)
            if marker_path.exists():
                marker = json.loads(marker_path.read_text())
                label = marker["source"] + (f":{marker['episode']}" if marker["episode"] else "")
                if marker["status"] == "skipped":
                    entry = {"input": label, "reason": marker["reason"]}
                    if marker.get("cut"):  # a cut video that strict=true left out
                        entry.update(claimed=marker["claimed"], decoded=marker["decoded"])
                    skipped.append(entry)
                elif marker["status"] == "truncated":
                    truncated.append(
                        {"input": label, "claimed": marker["claimed"], "decoded": marker["decoded"]}
                    )
                skipped.extend(marker["skipped_images"])
        part_index = {
            "part": self.part,
            "num_parts": self.num_parts,
            "plan_id": plan.plan_id,
            "shards": [infos[k].to_dict() for k in sorted(infos)],
            "skipped": skipped,
            "truncated": truncated,
            "seconds": round(elapsed, 3),
        }
        atomic_write_json(self.state / f"index.part-{self.part}-of-{self.num_parts}.json", part_index)
        merged = merge_indexes(self.output, self.num_parts, self.config)
        return merged if merged is not None else part_index


def merge_indexes(
    output: str | os.PathLike, num_parts: int, config: dict[str, Any] | None = None
) -> dict[str, Any] | None:
    """Write ``index.json`` from all parts' index files; ``None`` if some part is not finished."""
    state = Path(output) / STATE_DIR
    parts = []
    for i in range(num_parts):
        path = state / f"index.part-{i}-of-{num_parts}.json"
        if not path.exists():
            return None
        parts.append(json.loads(path.read_text()))
    shards = [
        ShardInfo(**{k: v for k, v in s.items() if k in ShardInfo.__dataclass_fields__})
        for p in parts
        for s in p["shards"]
    ]
    seen: set[tuple[str, str]] = set()
    skipped = []
    for p in parts:
        for s in p["skipped"]:
            key = (s["input"], s["reason"])
            if key not in seen:  # a source on a part boundary is read by both parts
                seen.add(key)
                skipped.append(s)
    truncated = {t["input"]: t for p in parts for t in p.get("truncated", [])}  # boundary sources twice
    write_index(
        output,
        shards,
        config=config,
        skipped=sorted(skipped, key=lambda s: s["input"]),
        truncated=[truncated[k] for k in sorted(truncated)],
    )
    with open(Path(output) / "index.json") as f:
        return json.load(f)
