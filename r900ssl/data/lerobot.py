"""Local LeRobot datasets (``codebase_version`` v2.1 and v3.0), read with pyarrow and PyAV.

The layouts, as LeRobot writes them (``lerobot/datasets/utils.py``, ``lerobot_dataset.py``)::

    meta/info.json           codebase_version, fps, features, data_path, video_path, chunks_size, ...
    v2.1  meta/episodes.jsonl                         {"episode_index", "tasks", "length"} per line
          data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet       one episode a file
          videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4
    v3.0  meta/episodes/chunk-*/file-*.parquet        episode_index, tasks, length, data/chunk_index,
                                                      data/file_index, dataset_from_index, dataset_to_index,
                                                      videos/<key>/{chunk_index,file_index,from_timestamp,to_timestamp}
          data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet                many episodes a file
          videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4      many episodes a file

Data rows carry ``timestamp`` (seconds from the episode start), ``frame_index``, ``episode_index``,
``index`` and ``task_index`` beside the features (``observation.state``, ``action``, ...). A video
frame is found as LeRobot finds it: the frame whose presentation time is closest to
``from_timestamp + timestamp`` (``from_timestamp`` is 0 in v2.1's one-episode videos), and it must lie
within ``tolerance_s`` (LeRobot's default 1e-4 s) of it. Image features stored in the parquet
(``dtype: image``, a struct of PNG/JPEG ``bytes`` and ``path``) are decoded from the row.

>>> ds = LeRobotFolder("my_dataset")                                   # doctest: +SKIP
>>> ds.camera_keys, len(ds.episodes)                                   # doctest: +SKIP
(['observation.images.front'], 50)
>>> ds.column(0, "action").shape, ds.frames(0, "observation.images.front").shape   # doctest: +SKIP
((300, 6), (300, 480, 640, 3))
"""

from __future__ import annotations

import functools
import json
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from r900ssl.errors import DataError, unknown_choice

INFO_PATH = "meta/info.json"
VERSIONS = ("v2.1", "v3.0")
TOLERANCE_S = 1e-4  # LeRobotDataset(tolerance_s=1e-4): how far a decoded frame may be from its timestamp
CAMERA_DTYPES = ("video", "image")
# Columns LeRobot adds to every dataset (lerobot/datasets/utils.py DEFAULT_FEATURES).
DEFAULT_FEATURES = ("timestamp", "frame_index", "episode_index", "index", "task_index")


def is_lerobot_dataset(path: str | os.PathLike) -> bool:
    """True for a folder holding ``meta/info.json``."""
    return (Path(path) / INFO_PATH).is_file()


@dataclass(frozen=True)
class VideoRef:
    """Where one camera of one episode lives: a file and the episode's time range in it (seconds)."""

    path: str
    from_timestamp: float
    to_timestamp: float | None


@dataclass
class EpisodeMeta:
    """One episode: its index, length, tasks, data file and row range in it, and its camera videos."""

    index: int
    length: int
    tasks: list[str]
    data_path: str
    from_row: int | None  # v3.0: global ``index`` range [from_row, to_row) in the data file
    to_row: int | None
    videos: dict[str, VideoRef] = field(default_factory=dict)
    labels: dict[str, Any] = field(default_factory=dict)  # r900ssl's episode labels (``r900ssl/attrs``), if any

    @property
    def name(self) -> str:
        return f"episode_{self.index:06d}"


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise DataError(f"cannot read {str(path)!r} as JSON ({err})") from None


def _column_array(column: Any) -> np.ndarray:
    """A pyarrow column of scalars or (fixed-size) lists -> (n,) or (n, d) numpy array."""
    import pyarrow as pa

    column = column.combine_chunks() if isinstance(column, pa.ChunkedArray) else column
    if pa.types.is_list(column.type) or pa.types.is_fixed_size_list(column.type) or pa.types.is_large_list(
        column.type
    ):
        n = len(column)
        values = column.flatten().to_numpy(zero_copy_only=False)
        return values.reshape(n, -1) if n else values.reshape(0, 0)
    return column.to_numpy(zero_copy_only=False)


class LeRobotFolder:
    """A local LeRobot dataset folder (v2.1 or v3.0); no hub access."""

    def __init__(self, root: str | os.PathLike, tolerance_s: float = TOLERANCE_S):
        self.root = Path(root)
        if not is_lerobot_dataset(self.root):
            raise DataError(f"{str(self.root)!r} is not a LeRobot dataset: {INFO_PATH} is missing")
        self.info = _read_json(self.root / INFO_PATH)
        self.version = str(self.info.get("codebase_version", ""))
        if self.version not in VERSIONS:
            raise DataError(
                f"LeRobot dataset {str(self.root)!r} has codebase_version {self.version!r}; "
                f"expected one of {', '.join(VERSIONS)}"
            )
        for key in ("fps", "features", "data_path"):
            if key not in self.info:
                raise DataError(f"LeRobot dataset {str(self.root)!r}: {INFO_PATH} lacks {key!r}")
        self.fps = float(self.info["fps"])
        self.features: dict[str, dict] = dict(self.info["features"])
        self.tolerance_s = float(tolerance_s)
        self.episodes = self._read_v21() if self.version == "v2.1" else self._read_v30()
        self.episodes.sort(key=lambda e: e.index)
        self._tables: dict[str, Any] = {}

    # --- metadata ---------------------------------------------------------------------------------
    @property
    def camera_keys(self) -> list[str]:
        return [k for k, f in self.features.items() if f.get("dtype") in CAMERA_DTYPES]

    @property
    def video_keys(self) -> list[str]:
        return [k for k, f in self.features.items() if f.get("dtype") == "video"]

    def _read_v21(self) -> list[EpisodeMeta]:
        path = self.root / "meta" / "episodes.jsonl"
        if not path.is_file():
            raise DataError(f"LeRobot v2.1 dataset {str(self.root)!r}: meta/episodes.jsonl is missing")
        chunks = int(self.info.get("chunks_size", 1000))
        out = []
        for line in path.read_text().splitlines():
            if not line.strip():
                continue
            row = json.loads(line)
            index = int(row["episode_index"])
            fmt = {"episode_chunk": index // chunks, "episode_index": index}
            videos = {}
            for key in self.video_keys:
                if not self.info.get("video_path"):
                    raise DataError(f"LeRobot dataset {str(self.root)!r}: video feature {key!r} but no video_path")
                rel = self.info["video_path"].format(video_key=key, **fmt)
                videos[key] = VideoRef(str(self.root / rel), 0.0, None)
            out.append(EpisodeMeta(index, int(row["length"]), list(row.get("tasks", [])),
                                   str(self.root / self.info["data_path"].format(**fmt)), None, None, videos))
        return out

    def _read_v30(self) -> list[EpisodeMeta]:
        import pyarrow.parquet as pq

        files = sorted((self.root / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
        if not files:
            raise DataError(f"LeRobot v3.0 dataset {str(self.root)!r}: no meta/episodes/chunk-*/file-*.parquet")
        out = []
        for f in files:
            table = pq.read_table(f)
            cols = table.column_names
            rows = table.to_pylist()
            for row in rows:
                index = int(row["episode_index"])
                data = self.info["data_path"].format(chunk_index=int(row["data/chunk_index"]),
                                                     file_index=int(row["data/file_index"]))
                videos = {}
                for key in self.video_keys:
                    if f"videos/{key}/chunk_index" not in cols:
                        raise DataError(f"LeRobot dataset {str(self.root)!r}: episodes lack videos/{key}/chunk_index")
                    rel = self.info["video_path"].format(video_key=key,
                                                         chunk_index=int(row[f"videos/{key}/chunk_index"]),
                                                         file_index=int(row[f"videos/{key}/file_index"]))
                    videos[key] = VideoRef(str(self.root / rel), float(row[f"videos/{key}/from_timestamp"]),
                                           float(row[f"videos/{key}/to_timestamp"]))
                tasks = row.get("tasks") or []
                labels = json.loads(row["r900ssl/attrs"]) if row.get("r900ssl/attrs") else {}
                out.append(EpisodeMeta(index, int(row["length"]), list(tasks), str(self.root / data),
                                       int(row["dataset_from_index"]), int(row["dataset_to_index"]), videos, labels))
        return out

    def episode(self, e: int) -> EpisodeMeta:
        """The ``e``-th episode (position in :attr:`episodes`, sorted by episode index)."""
        if not 0 <= e < len(self.episodes):
            raise DataError(f"LeRobot dataset {str(self.root)!r} has {len(self.episodes)} episodes; asked for {e}")
        return self.episodes[e]

    # --- tabular data -----------------------------------------------------------------------------
    def _table(self, path: str):
        import pyarrow.parquet as pq

        if path not in self._tables:
            if not Path(path).is_file():
                raise DataError(f"LeRobot data file {path!r} is missing")
            self._tables = {path: pq.read_table(path)}  # one file at a time: bounded memory
        return self._tables[path]

    def rows(self, e: int):
        """The episode's rows of its data file (a pyarrow Table), checked against its length."""
        import pyarrow.compute as pc

        ep = self.episode(e)
        table = self._table(ep.data_path)
        if ep.from_row is not None:
            index = table.column("index")
            table = table.filter(pc.and_(pc.greater_equal(index, ep.from_row), pc.less(index, ep.to_row)))
        else:
            table = table.filter(pc.equal(table.column("episode_index"), ep.index))
        if table.num_rows != ep.length:
            raise DataError(
                f"LeRobot episode {ep.index} in {ep.data_path!r}: {table.num_rows} data rows; "
                f"meta says length {ep.length}"
            )
        return table

    def column(self, e: int, key: str) -> np.ndarray:
        """One feature of episode ``e`` as ``(n,)`` or ``(n, d)`` numpy array."""
        table = self.rows(e)
        if key not in table.column_names:
            choices = [c for c in table.column_names if c not in self.camera_keys]
            raise unknown_choice("LeRobot column", key, choices)
        return _column_array(table.column(key))

    def timestamps(self, e: int) -> np.ndarray:
        return np.asarray(self.column(e, "timestamp"), dtype=np.float64).reshape(-1)

    # --- frames -----------------------------------------------------------------------------------
    def _check_camera(self, camera: str) -> None:
        if camera not in self.camera_keys:
            raise unknown_choice("LeRobot camera", camera, self.camera_keys)

    def iter_frames(self, e: int, camera: str, wanted: Sequence[int] | None = None
                    ) -> Iterator[tuple[int, np.ndarray, float]]:
        """Yield ``(frame_index, rgb uint8 HWC, timestamp)`` for the sorted ``wanted`` frames of episode ``e``."""
        self._check_camera(camera)
        ts = self.timestamps(e)
        order = range(len(ts)) if wanted is None else sorted({int(i) for i in wanted})
        if self.features[camera]["dtype"] == "image":
            import cv2

            col = self.rows(e).column(camera).combine_chunks().to_pylist()
            for i in order:
                cell = col[i]
                data = cell.get("bytes") if isinstance(cell, dict) else cell
                if data is None and isinstance(cell, dict) and cell.get("path"):
                    data = (self.root / cell["path"]).read_bytes()
                img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR) if data is not None else None
                if img is None:
                    raise DataError(f"LeRobot episode {self.episode(e).index}: {camera} frame {i} cannot be decoded")
                yield i, cv2.cvtColor(img, cv2.COLOR_BGR2RGB), float(ts[i])
            return
        ref = self.episode(e).videos[camera]
        for i, img in decode_at(ref.path, [ref.from_timestamp + float(ts[i]) for i in order], self.tolerance_s,
                                 indices=list(order)):
            yield i, img, float(ts[i])

    def frames(self, e: int, camera: str) -> np.ndarray:
        """Every frame of episode ``e`` from ``camera``: ``(n, H, W, 3)`` uint8 RGB."""
        return np.stack([img for _, img, _ in self.iter_frames(e, camera)])


@functools.lru_cache(maxsize=4)
def _cached(root: str, stamp: int, tolerance_s: float) -> LeRobotFolder:
    return LeRobotFolder(root, tolerance_s)


def open_folder(root: str | os.PathLike, tolerance_s: float = TOLERANCE_S) -> LeRobotFolder:
    """A :class:`LeRobotFolder` shared by the callers that read one episode each (sharding, policy frames),
    so the episode table is read once; reopened when ``meta/info.json`` changes (LeRobot rewrites it on
    every saved episode)."""
    info = Path(root) / INFO_PATH
    stamp = info.stat().st_mtime_ns if info.is_file() else 0
    return _cached(str(Path(root).resolve()), stamp, float(tolerance_s))


def decode_at(path: str, query_ts: Sequence[float], tolerance_s: float = TOLERANCE_S,
              indices: Sequence[int] | None = None) -> Iterator[tuple[int, np.ndarray]]:
    """Decode the frames of the video ``path`` closest to the increasing ``query_ts`` (seconds).

    Seeks to the key frame before the first query, decodes up to the last one, and matches each
    query to the decoded frame of closest presentation time, as LeRobot's ``decode_video_frames``;
    a match farther than ``tolerance_s`` raises a one-line :class:`DataError`.
    """
    import av

    indices = list(range(len(query_ts))) if indices is None else list(indices)
    if not query_ts:
        return
    if not Path(path).is_file():
        raise DataError(f"LeRobot video {path!r} is missing")
    try:
        container = av.open(path)
    except av.error.FFmpegError as err:
        raise DataError(f"LeRobot video {path!r} cannot be opened ({err})") from None
    with container:
        stream = container.streams.video[0]
        stream.thread_type = "AUTO"
        base = Fraction(stream.time_base) if stream.time_base is not None else Fraction(1, 1)
        first, last = float(query_ts[0]), float(query_ts[-1])
        if first > 0:
            container.seek(int(first / base), stream=stream, backward=True, any_frame=False)
        q = 0
        prev: tuple[float, np.ndarray] | None = None
        for frame in container.decode(stream):
            if frame.pts is None:
                continue
            t = float(frame.pts * base)
            cur = (t, frame)
            # Settle every query that lies before this frame: its closest frame is prev or this one.
            while q < len(query_ts) and query_ts[q] <= t:
                best = cur if prev is None or abs(t - query_ts[q]) <= abs(prev[0] - query_ts[q]) else prev
                yield indices[q], _checked(best, query_ts[q], tolerance_s, path)
                q += 1
            if q >= len(query_ts):
                return
            prev = cur
            if t > last + 1.0:
                break
        while q < len(query_ts) and prev is not None:  # queries past the last decoded frame
            yield indices[q], _checked(prev, query_ts[q], tolerance_s, path)
            q += 1
    if q < len(query_ts):
        raise DataError(f"LeRobot video {path!r} holds no frame near t={query_ts[q]:.4f} s")


def _checked(best: tuple[float, Any], query: float, tolerance_s: float, path: str) -> np.ndarray:
    t, frame = best
    if abs(t - query) >= tolerance_s:
        raise DataError(
            f"LeRobot video {path!r}: the closest frame to t={query:.6f} s is at {t:.6f} s, "
            f"farther than tolerance_s={tolerance_s}"
        )
    return frame.to_ndarray(format="rgb24")
