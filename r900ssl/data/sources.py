"""Frame sources for sharding: videos (PyAV, OpenCV as a fallback), image folders, episode files, LeRobot
dataset folders (``camera=observation.images.<name>``, one source per episode, see :mod:`r900ssl.data.lerobot`)
and robomimic HDF5 files (``camera=<obs image key>``, e.g. ``agentview_image``; ``top`` picks its default camera).

Every source yields ``(frame_index, bgr_uint8_HWC, timestamp_s)`` for the frames it is asked for,
streaming (one frame in memory at a time). Discovery is deterministic: inputs and the files under
a directory are sorted, so the same input always gives the same sources in the same order.

Videos are decoded with PyAV (FFmpeg's own bindings): the frame count of a video is the number of
frames in its container index (mp4/mov) or, where there is none (mkv, webm, fragmented mp4), the
number of video packets found by demuxing the file (no decoding), and a frame's timestamp is its
presentation time (pts x time base), so variable-frame-rate files keep their true times. Without
PyAV, or when PyAV cannot open a file, OpenCV reads it (count from ``CAP_PROP_FRAME_COUNT``, an
estimate for files without an index; timestamps ``i / fps``).

A source whose header cannot be read is reported at discovery. A video that stops before its
announced frames (a cut or crashed recording) keeps the frames that decoded; :func:`iter_frames`
reports it in ``status`` as truncated with both counts.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import h5py

try:
    import av
except ImportError:  # OpenCV decodes videos instead
    av = None
import numpy as np

from r900ssl.data.episodes import CAMERAS, EpisodeReader
from r900ssl.errors import DataError, unknown_choice
from r900ssl.spec import CONTROL_HZ

VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm")
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")
EPISODE_SUFFIXES = (".hdf5", ".h5")
_EPISODE_CHUNK = 64  # frames read from HDF5 per slice: amortises per-read overhead, bounded memory


class CorruptInput(DataError):
    """A video, image or episode that cannot be decoded (or decodes fewer frames than announced)."""


@dataclass(frozen=True)
class Source:
    """One stream of frames. ``label`` is the path as stored in the samples' JSON: relative to the
    parent of the input argument it was found under, so moving the data does not change shards."""

    kind: str  # "video" | "images" | "episode" | "lerobot" | "robomimic"
    path: str
    label: str
    frames: int  # frames announced by the header / files on disk (before stride)
    episode: str | None = None
    camera: str | None = None
    fps: float | None = None
    bytes: int = 0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class Skipped:
    """An input (or one image) left out, and why."""

    input: str
    reason: str

    def to_dict(self) -> dict[str, str]:
        return {"input": self.input, "reason": self.reason}


def open_video(path: str, threads: int | None = None) -> cv2.VideoCapture:
    params = [] if threads is None else [cv2.CAP_PROP_N_THREADS, int(threads)]
    return cv2.VideoCapture(path, cv2.CAP_FFMPEG, params)


def _av_open(path: str) -> Any | None:
    """The PyAV container of a file with a video stream, or ``None`` (no PyAV, or it cannot open it)."""
    if av is None:
        return None
    try:
        container = av.open(path)
    except (av.error.FFmpegError, OSError, ValueError):
        return None
    if not container.streams.video:
        container.close()
        return None
    return container


def _av_frame_count(container: Any) -> int:
    """Frames of the first video stream: the container index's count, else its demuxed packets."""
    stream = container.streams.video[0]
    if stream.frames > 0:
        return int(stream.frames)
    count = 0
    try:
        for packet in container.demux(stream):
            if packet.size:
                count += 1
    except av.error.FFmpegError:
        pass  # a file cut inside a packet: the packets before it count
    return count


def _video_source(path: Path, label: str) -> Source | Skipped:
    container = _av_open(str(path))
    if container is not None:
        try:
            stream = container.streams.video[0]
            rate = stream.average_rate or stream.guessed_rate
            fps = float(rate) if rate else None
            frames = _av_frame_count(container)
        finally:
            container.close()
    else:
        cap = open_video(str(path))
        try:
            if not cap.isOpened():
                return Skipped(label, "corrupt: neither PyAV nor OpenCV can open the video")
            frames = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
            fps = float(cap.get(cv2.CAP_PROP_FPS))
        finally:
            cap.release()
    if frames <= 0:
        return Skipped(label, "corrupt: the video holds no frames")
    fps = fps if fps is not None and math.isfinite(fps) and fps > 0 else None
    return Source("video", str(path), label, frames, fps=fps, bytes=path.stat().st_size)


def count_video_frames(path: str | os.PathLike) -> tuple[int, int]:
    """``(announced, decoded)`` frames of a video, decoding all of it (what ffprobe's
    ``-count_frames`` reports as ``nb_read_frames`` is ``decoded``)."""
    found = _video_source(Path(path), str(path))
    if isinstance(found, Skipped):
        raise CorruptInput(f"video {str(path)!r}: {found.reason}")
    status: dict[str, Any] = {}
    for _ in _iter_video(found, set(), None, status):
        pass
    return found.frames, status["decoded"]


def _image_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file())


def _lerobot_sources(path: Path, label: str, camera: str) -> list[Source | Skipped]:
    from r900ssl.data.lerobot import LeRobotFolder

    try:
        ds = LeRobotFolder(path)
    except DataError as err:
        return [Skipped(label, f"corrupt: {err}")]
    if camera not in ds.camera_keys:
        return [Skipped(label, f"no camera {camera!r} in this LeRobot dataset; cameras: {', '.join(ds.camera_keys)}")]
    return [Source("lerobot", str(path), label, ep.length, episode=ep.name, camera=camera, fps=ds.fps)
            for ep in ds.episodes]


def _robomimic_sources(path: Path, label: str, camera: str) -> list[Source | Skipped]:
    from r900ssl.data.formats import _robomimic_camera
    from r900ssl.data.robomimic import RobomimicFile

    try:
        f = RobomimicFile(path)
    except DataError as err:
        return [Skipped(label, f"corrupt: {err}")]
    try:
        key = _robomimic_camera(f, None if camera in CAMERAS else camera)
        return [Source("robomimic", str(path), label, f.num_samples(d), episode=d, camera=key,
                       fps=float(CONTROL_HZ), bytes=path.stat().st_size) for d in f.demos]
    except DataError as err:
        return [Skipped(label, str(err))]
    finally:
        f.close()


def _episode_sources(path: Path, label: str, camera: str) -> list[Source | Skipped]:
    from r900ssl.data.formats import detect_format

    if detect_format(path) == "robomimic":
        return _robomimic_sources(path, label, camera)
    if camera not in CAMERAS:
        return [Skipped(label, f"camera {camera!r} is not an episode-file camera; choices: {', '.join(CAMERAS)}")]
    try:
        reader = EpisodeReader(path)
    except DataError as err:
        return [Skipped(label, f"corrupt: {err}")]
    out: list[Source | Skipped] = []
    with reader:
        for name in reader.names():
            if reader[name].camera(camera) is None:
                out.append(Skipped(f"{label}:{name}", f"no {camera}_rgb stored (camera={camera})"))
                continue
            out.append(
                Source(
                    "episode",
                    str(path),
                    label,
                    reader.num_frames(name),
                    episode=name,
                    camera=camera,
                    fps=float(CONTROL_HZ),
                    bytes=path.stat().st_size,
                )
            )
    return out


def discover(
    inputs: str | os.PathLike | Sequence[str | os.PathLike], camera: str = "top"
) -> tuple[list[Source], list[Skipped]]:
    """Find the sources under ``inputs`` (files or directories, searched recursively), sorted.

    ``camera`` is ``top | bottom`` for episode files, a LeRobot camera key (``observation.images.<name>``)
    for LeRobot folders, or a robomimic obs image key. Raises DataError for a missing path, an
    unsupported file type, an unknown camera, or when nothing is found.
    """
    from r900ssl.data.lerobot import is_lerobot_dataset

    items = [inputs] if isinstance(inputs, (str, os.PathLike)) else list(inputs)
    if not items:
        raise DataError("input is empty, expected videos, image folders or episode files")
    sources: list[Source] = []
    skipped: list[Skipped] = []

    def add(found: Source | Skipped | list) -> None:
        for item in found if isinstance(found, list) else [found]:
            (sources if isinstance(item, Source) else skipped).append(item)

    for item in sorted({str(Path(i)) for i in items}):
        root = Path(item)
        if not root.exists():
            raise DataError(f"input {item!r} does not exist")
        base = root.parent

        def label_of(p: Path, base: Path = base) -> str:
            return p.relative_to(base).as_posix()

        if root.is_file():
            suffix = root.suffix.lower()
            if suffix in VIDEO_SUFFIXES:
                add(_video_source(root, label_of(root)))
            elif suffix in EPISODE_SUFFIXES:
                add(_episode_sources(root, label_of(root), camera))
            elif suffix in IMAGE_SUFFIXES:
                raise DataError(f"input {item!r} is a single image; pass the folder that holds the images")
            else:
                kinds = ", ".join(VIDEO_SUFFIXES + EPISODE_SUFFIXES)
                raise DataError(
                    f"input {item!r} has an unsupported type {suffix!r}; expected one of {kinds} or a folder"
                )
            continue
        found_any = False
        for dirpath, dirnames, filenames in os.walk(root):
            dirnames.sort()
            folder = Path(dirpath)
            if is_lerobot_dataset(folder):  # its mp4 files are episodes of the dataset, not loose videos
                add(_lerobot_sources(folder, label_of(folder), camera))
                dirnames[:] = []
                found_any = True
                continue
            files = sorted(filenames)
            if any(Path(f).suffix.lower() in IMAGE_SUFFIXES for f in files):
                images = _image_files(folder)
                add(Source("images", str(folder), label_of(folder), len(images)))
                found_any = True
            for f in files:
                p = folder / f
                suffix = p.suffix.lower()
                if suffix in VIDEO_SUFFIXES:
                    add(_video_source(p, label_of(p)))
                    found_any = True
                elif suffix in EPISODE_SUFFIXES:
                    add(_episode_sources(p, label_of(p), camera))
                    found_any = True
        if not found_any:
            raise DataError(f"input {item!r} holds no videos, image folders or episode files")
    if camera not in CAMERAS and not any(s.kind in ("lerobot", "robomimic") for s in sources):
        raise unknown_choice("camera", camera, CAMERAS)
    return sources, skipped


def short_side_size(height: int, width: int, short: int) -> tuple[int, int]:
    """``(width, height)`` with the shorter side ``short`` px and the aspect ratio kept."""
    scale = short / min(height, width)
    return (
        (short, max(1, round(height * scale))) if width <= height else (max(1, round(width * scale)), short)
    )


def resize_short_side(img: np.ndarray, short: int | None) -> np.ndarray:
    """Resize so that the shorter side is ``short`` px (aspect kept); ``None`` keeps the size.

    Shrinking by 2x or more first takes OpenCV's fast integer box filter (INTER_AREA by an exact
    integer factor: every source pixel counted once, no aliasing), then finishes the remaining
    < 2x with bilinear interpolation; the direct non-integer INTER_AREA costs 3-4x as much."""
    if short is None:
        return img
    h, w = img.shape[:2]
    if min(h, w) == short:
        return img
    size = short_side_size(h, w, short)
    scale = short / min(h, w)
    if scale >= 1:
        return cv2.resize(img, size, interpolation=cv2.INTER_LINEAR)
    k = int(1 / scale)
    if k >= 2:
        if h % k or w % k:
            return cv2.resize(img, size, interpolation=cv2.INTER_AREA)
        img = cv2.resize(img, (w // k, h // k), interpolation=cv2.INTER_AREA)
        if img.shape[1] == size[0] and img.shape[0] == size[1]:
            return img
    return cv2.resize(img, size, interpolation=cv2.INTER_LINEAR)


def iter_frames(
    source: Source,
    wanted: Sequence[int],
    skipped: list[Skipped] | None = None,
    threads: int | None = None,
    resize: int | None = None,
    status: dict[str, Any] | None = None,
) -> Iterator[tuple[int, np.ndarray, float | None]]:
    """Yield ``(frame_index, bgr, timestamp)`` for the sorted frame indices ``wanted``, resized to
    short side ``resize`` (``None``: original size).

    A video is always decoded to its end (frames not wanted are only decoded, not converted) so
    that truncation is detected the same way whichever frames a caller wants. When it is done,
    ``status`` (if given) holds ``claimed`` (``source.frames``), ``decoded`` and ``truncated``
    (decoded < claimed: the file stops mid-stream; its decoded frames were yielded). An unreadable
    image is skipped and appended to ``skipped``.
    """
    wanted_set = set(wanted)
    if source.kind == "video":
        for i, img, t in _iter_video(source, wanted_set, threads, status):
            yield i, resize_short_side(img, resize), t
    elif source.kind == "images":
        files = _image_files(Path(source.path))
        if len(files) != source.frames:
            raise CorruptInput(
                f"image folder {source.label!r} changed while sharding ({len(files)} != {source.frames} images)"
            )
        for i in sorted(wanted_set):
            img = cv2.imread(str(files[i]), cv2.IMREAD_COLOR)
            if img is None:
                if skipped is not None:
                    skipped.append(
                        Skipped(f"{source.label}/{files[i].name}", "corrupt: cannot decode the image")
                    )
                continue
            yield i, resize_short_side(img, resize), None
    elif source.kind == "episode":
        with h5py.File(source.path, "r") as f:
            ds = f["data"][source.episode]["obs"][f"{source.camera}_rgb"]
            order = sorted(wanted_set)
            for start in range(0, len(order), _EPISODE_CHUNK):
                chunk = order[start : start + _EPISODE_CHUNK]
                block = ds[chunk[0] : chunk[-1] + 1]
                for i in chunk:
                    rgb = block[i - chunk[0]]
                    yield i, resize_short_side(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), resize), i / CONTROL_HZ
    elif source.kind == "lerobot":
        from r900ssl.data.lerobot import open_folder

        ds = open_folder(source.path)
        e = next(i for i, ep in enumerate(ds.episodes) if ep.name == source.episode)
        try:
            for i, rgb, t in ds.iter_frames(e, str(source.camera), sorted(wanted_set)):
                yield i, resize_short_side(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), resize), t
        except DataError as err:  # a missing, short or out-of-sync video: skipped (or fatal with strict)
            if isinstance(err, CorruptInput):
                raise
            raise CorruptInput(f"{source.label}:{source.episode}: {err}") from None
    elif source.kind == "robomimic":
        from r900ssl.data.robomimic import RobomimicFile

        f = RobomimicFile(source.path)
        try:
            order = sorted(wanted_set)
            for start in range(0, len(order), _EPISODE_CHUNK):
                chunk = order[start : start + _EPISODE_CHUNK]
                block = f.frames(str(source.episode), str(source.camera), slice(chunk[0], chunk[-1] + 1))
                for i in chunk:
                    rgb = block[i - chunk[0]]
                    yield i, resize_short_side(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), resize), i / CONTROL_HZ
        finally:
            f.close()
    else:  # pragma: no cover - kinds are created by discover()
        raise AssertionError(source.kind)


def truncation_reason(label: str, claimed: int, decoded: int) -> str:
    return f"video {label!r} is truncated: decoded {decoded} of {claimed} frames"


def _iter_video(
    source: Source, wanted: set[int], threads: int | None, status: dict[str, Any] | None = None
) -> Iterator[tuple[int, np.ndarray, float | None]]:
    status = {} if status is None else status
    status.update(claimed=source.frames, decoded=0, truncated=False)
    container = _av_open(source.path)
    frames = (
        _iter_av(container, source, wanted, threads, status)
        if container is not None
        else _iter_cv(source, wanted, threads, status)
    )
    yield from frames
    status["truncated"] = status["decoded"] < source.frames


def _iter_av(
    container: Any, source: Source, wanted: set[int], threads: int | None, status: dict[str, Any]
) -> Iterator[tuple[int, np.ndarray, float | None]]:
    """Decode every frame of the first video stream in presentation order; an error in the data
    (a cut file) ends the stream after the frames decoded so far."""
    stream = container.streams.video[0]
    # FFmpeg's default slice threading: frame threading drops the frames in flight when a cut file
    # fails to decode, so counts would fall short of what the file holds
    if threads is not None:
        stream.thread_count = int(threads)
    time_base = stream.time_base
    i = 0
    last: float | None = None

    def decoded(frames: Any) -> Iterator[tuple[int, np.ndarray, float | None]]:
        nonlocal i, last
        for frame in frames:
            if i >= source.frames:  # more than the index announced: the plan has no slot for it
                continue
            if frame.pts is not None and time_base is not None:
                t = float(frame.pts * time_base)
            elif last is not None and source.fps:
                t = last + 1.0 / source.fps
            else:
                t = i / source.fps if source.fps else None
            last = t
            if i in wanted:
                yield i, frame.to_ndarray(format="bgr24"), t
            i += 1
            status["decoded"] = i

    try:
        for packet in container.demux(stream):
            try:
                yield from decoded(packet.decode())
            except av.error.FFmpegError:
                if packet.size == 0:
                    break  # the final flush failed: nothing more to decode
                continue  # a damaged packet: later packets (and the decoder's buffer) may still decode
    except av.error.FFmpegError:
        pass  # the demuxer hit the cut: flush what the decoder holds
    finally:
        try:
            yield from decoded(stream.codec_context.decode(None))
        except av.error.FFmpegError:
            pass
        finally:
            container.close()


def _iter_cv(
    source: Source, wanted: set[int], threads: int | None, status: dict[str, Any]
) -> Iterator[tuple[int, np.ndarray, float | None]]:
    cap = open_video(source.path, threads)
    if not cap.isOpened():
        raise CorruptInput(f"video {source.label!r} cannot be opened")
    try:
        for i in range(source.frames):
            if i in wanted:
                ok, frame = cap.read()
            else:
                ok, frame = cap.grab(), None
            if not ok:
                return
            status["decoded"] = i + 1
            if frame is not None:
                yield i, frame, (i / source.fps if source.fps else None)
    finally:
        cap.release()
