"""Write r900ssl episodes as a LeRobot v3.0 dataset folder or as a robomimic HDF5 file.

LeRobot v3.0 (the layout ``LeRobotDataset.create`` / ``save_episode`` writes; ``lerobot/datasets/utils.py``)::

    meta/info.json                                   codebase_version v3.0, fps, features, path templates
    meta/tasks.parquet                               task string (index) -> task_index
    meta/stats.json                                  min / max / mean / std / count per feature
    meta/episodes/chunk-000/file-000.parquet         one row per episode (length, row range, video times, labels)
    data/chunk-000/file-000.parquet                  every step: observation.state, action, timestamp, ...
    videos/observation.images.<camera>/chunk-000/file-000.mp4   all episodes back to back (H.264, yuv420p)

``observation.state`` is the 5-D proprio, ``action`` the 5-D action, ``observation.flags`` (when every
episode has them) grasped / placed / stacked; each episode's labels (success, task, subtask, stage, seed,
starts, meta) are a JSON column ``r900ssl/attrs`` of the episodes table, its task string is ``task``.

robomimic (what ``robomimic/utils/dataset.py`` ``SequenceDataset`` and
``file_utils.get_env_metadata_from_dataset`` read)::

    data/                  attrs: total, env_args (JSON: env_name, type, env_kwargs)
    data/demo_<i>/         attrs: num_samples, r900ssl_name and the episode labels
    data/demo_<i>/obs/     top_rgb, bottom_rgb (if stored), proprio, flags (if stored)
    data/demo_<i>/next_obs/ the same keys one step later (the last step repeats the last observation), as
                           robomimic's own datasets hold them: its training reads them by default
    data/demo_<i>/actions, rewards (1.0 at the last step of a successful episode), dones (1 at the last step)
    mask/train, mask/valid demo names of a seeded split by episode

``demo_<i>`` follow the sorted r900ssl names (robomimic sorts by ``int(name[5:])``).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from r900ssl.data.episodes import CAMERAS, EpisodeReader
from r900ssl.errors import DataError, unknown_choice
from r900ssl.io import TMP_MARK, atomic_write_json, fsync_path, replace_durably, temp_sibling
from r900ssl.spec import ACTION_NAMES, CONTROL_HZ

CODEBASE_VERSION = "v3.0"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
FLAG_NAMES = ["grasped", "placed", "stacked"]
ENV_IDS = {"stack_two_layer": "r900ssl/StackTwoLayer-v0", "stack_extended": "r900ssl/StackExtended-v0",
           "push": "r900ssl/PlanarPush-v0"}
ROBOMIMIC_ENV_TYPE = 4  # not a robomimic EnvType (1 robosuite, 2 gym, 3 ig_momart): a foreign environment


def _episodes(source: str | os.PathLike | Iterable[str | os.PathLike], only_success: bool) -> tuple[EpisodeReader, list[str]]:
    reader = EpisodeReader(source)
    names = [n for n in reader.names() if not only_success or bool(reader.attrs(n).get("success", False))]
    if not names:
        raise DataError(f"no episodes to export in {source!r} (only_success={only_success})")
    return reader, names


def _jsonable(attrs: dict[str, Any]) -> dict[str, Any]:
    out = {}
    for k, v in attrs.items():
        if isinstance(v, np.generic):
            v = v.item()
        elif isinstance(v, (tuple, list, np.ndarray)):
            v = [float(x) for x in np.asarray(v).reshape(-1)]
        out[k] = v
    return out


def _atomic_dir(output: Path, overwrite: bool) -> Path:
    if output.exists() and not overwrite:
        raise DataError(f"output {str(output)!r} exists; pass overwrite=true to replace it")
    output.parent.mkdir(parents=True, exist_ok=True)
    return Path(tempfile.mkdtemp(prefix=output.name + TMP_MARK, dir=output.parent))


def _finish_dir(tmp: Path, output: Path) -> None:
    if output.exists():
        shutil.rmtree(output) if output.is_dir() else output.unlink()
    os.replace(tmp, output)
    fsync_path(output.parent)


# ----------------------------------------------------------------------------------------------
# LeRobot v3.0


def _video_writer(path: Path, fps: int, width: int, height: int, codec: str):
    import av

    path.parent.mkdir(parents=True, exist_ok=True)
    container = av.open(str(path), mode="w")
    stream = container.add_stream(codec, rate=fps)
    stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
    stream.options = {"g": "2", "crf": "18"} if codec == "libx264" else {"g": "2"}
    return container, stream


def _stats(x: np.ndarray) -> dict[str, list]:
    x = np.asarray(x, dtype=np.float64)
    return {"min": x.min(0).tolist(), "max": x.max(0).tolist(), "mean": x.mean(0).tolist(),
            "std": x.std(0).tolist(), "count": [len(x)]}


def _image_stats(sums: np.ndarray, sq: np.ndarray, lo: np.ndarray, hi: np.ndarray, n: int) -> dict[str, list]:
    """Per-channel stats of images in [0, 1], shaped (3, 1, 1) as LeRobot stores them."""
    mean = sums / n
    std = np.sqrt(np.maximum(sq / n - mean**2, 0.0))
    shape = lambda v: np.asarray(v, dtype=np.float64).reshape(3, 1, 1).tolist()
    return {"min": shape(lo), "max": shape(hi), "mean": shape(mean), "std": shape(std), "count": [n]}


def _write_tasks(path: Path, tasks: list[str]) -> None:
    """``meta/tasks.parquet`` as pandas writes a DataFrame indexed by the task string (LeRobot's ``write_tasks``)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    pandas_meta = {"index_columns": ["task"], "column_indexes": [], "columns": [
        {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": None},
        {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64",
         "metadata": None}], "creator": {"library": "pyarrow", "version": pa.__version__}, "pandas_version": "2.2.0"}
    table = pa.table({"task_index": pa.array(range(len(tasks)), pa.int64()), "task": pa.array(tasks, pa.string())})
    table = table.replace_schema_metadata({b"pandas": json.dumps(pandas_meta).encode()})
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, path)


def write_lerobot(source: str | os.PathLike | Iterable[str | os.PathLike], output: str | os.PathLike,
                  fps: int = CONTROL_HZ, cameras: Iterable[str] = CAMERAS, only_success: bool = False,
                  robot_type: str = "r900ssl_sim", codec: str = "libx264", overwrite: bool = False) -> Path:
    """Write the episodes of ``source`` as a LeRobot v3.0 dataset in ``output`` (written aside, then renamed)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    reader, names = _episodes(source, only_success)
    output = Path(output)
    tmp = _atomic_dir(output, overwrite)
    try:
        first = reader.load(names[0])
        cams = [c for c in cameras if first.camera(c) is not None]
        if not cams:
            raise DataError(f"the first episode {names[0]!r} stores none of the cameras {list(cameras)}")
        has_flags = all(reader[n].flags is not None for n in names)
        tasks: list[str] = []
        writers: dict[str, Any] = {}
        img_acc: dict[str, list] = {}
        shapes: dict[str, tuple[int, int]] = {}
        data_cols: dict[str, list] = {k: [] for k in ("observation.state", "action", "observation.flags", "timestamp",
                                                     "frame_index", "episode_index", "index", "task_index")}
        ep_rows: list[dict[str, Any]] = []
        total = 0
        for e, name in enumerate(names):
            ep = reader.load(name)
            n = len(ep)
            task = str(ep.attrs.get("task", "r900ssl"))
            if task not in tasks:
                tasks.append(task)
            row: dict[str, Any] = {"episode_index": e, "tasks": [task], "length": n,
                                   "data/chunk_index": 0, "data/file_index": 0,
                                   "dataset_from_index": total, "dataset_to_index": total + n}
            for cam in cams:
                frames = ep.camera(cam)
                if frames is None:
                    raise DataError(f"episode {name!r} has no {cam}_rgb; every exported episode needs the cameras {cams}")
                key = f"observation.images.{cam}"
                h, w = int(frames.shape[1]), int(frames.shape[2])
                if key not in writers:
                    if h % 2 or w % 2:
                        raise DataError(f"{cam} frames are {h}x{w}; H.264 yuv420p needs even sizes")
                    writers[key] = _video_writer(tmp / VIDEO_PATH.format(video_key=key, chunk_index=0, file_index=0),
                                                 fps, w, h, codec)
                    shapes[key] = (h, w)
                    img_acc[key] = [np.zeros(3), np.zeros(3), np.full(3, np.inf), np.full(3, -np.inf), 0]
                if shapes[key] != (h, w):
                    raise DataError(f"episode {name!r}: {cam} frames are {h}x{w}; the first episode's are "
                                    f"{shapes[key][0]}x{shapes[key][1]} (one video size per camera)")
                container, stream = writers[key]
                for img in frames:
                    import av

                    for packet in stream.encode(av.VideoFrame.from_ndarray(np.ascontiguousarray(img), format="rgb24")):
                        container.mux(packet)
                f01 = frames.reshape(-1, 3).astype(np.float64) / 255.0
                acc = img_acc[key]
                acc[0] += f01.sum(0)
                acc[1] += (f01**2).sum(0)
                acc[2] = np.minimum(acc[2], f01.min(0))
                acc[3] = np.maximum(acc[3], f01.max(0))
                acc[4] += len(frames)
                start = total / fps
                row.update({f"videos/{key}/chunk_index": 0, f"videos/{key}/file_index": 0,
                            f"videos/{key}/from_timestamp": start, f"videos/{key}/to_timestamp": start + n / fps})
            row.update({"meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0,
                        "r900ssl/name": name, "r900ssl/attrs": json.dumps(_jsonable(ep.attrs))})
            ep_rows.append(row)
            data_cols["observation.state"].append(np.asarray(ep.proprio, np.float32))
            data_cols["action"].append(np.asarray(ep.actions, np.float32))
            if has_flags:
                data_cols["observation.flags"].append(np.asarray(ep.flags, np.float32))
            data_cols["timestamp"].append((np.arange(n) / fps).astype(np.float32))
            data_cols["frame_index"].append(np.arange(n, dtype=np.int64))
            data_cols["episode_index"].append(np.full(n, e, np.int64))
            data_cols["index"].append(np.arange(total, total + n, dtype=np.int64))
            data_cols["task_index"].append(np.full(n, tasks.index(task), np.int64))
            total += n
        for container, stream in writers.values():
            for packet in stream.encode():
                container.mux(packet)
            container.close()

        arrays = {k: np.concatenate(v) for k, v in data_cols.items() if v}
        table = {}
        for k, v in arrays.items():
            if v.ndim == 2:
                table[k] = pa.FixedSizeListArray.from_arrays(pa.array(v.reshape(-1)), v.shape[1])
            else:
                table[k] = pa.array(v)
        data_path = tmp / DATA_PATH.format(chunk_index=0, file_index=0)
        data_path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.table(table), data_path)
        ep_path = tmp / EPISODES_PATH.format(chunk_index=0, file_index=0)
        ep_path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.Table.from_pylist(ep_rows), ep_path)
        _write_tasks(tmp / "meta" / "tasks.parquet", tasks)

        vec = lambda dim, names: {"dtype": "float32", "shape": [dim], "names": names}
        features: dict[str, Any] = {}
        for key, (h, w) in shapes.items():
            features[key] = {"dtype": "video", "shape": [h, w, 3], "names": ["height", "width", "channels"],
                             "info": {"video.height": h, "video.width": w, "video.codec": "h264" if codec == "libx264" else codec,
                                      "video.pix_fmt": "yuv420p", "video.is_depth_map": False, "video.fps": int(fps),
                                      "video.channels": 3, "has_audio": False}}
        features["observation.state"] = vec(5, list(ACTION_NAMES))
        features["action"] = vec(5, list(ACTION_NAMES))
        if has_flags:
            features["observation.flags"] = vec(3, FLAG_NAMES)
        features.update({"timestamp": {"dtype": "float32", "shape": [1], "names": None},
                         "frame_index": {"dtype": "int64", "shape": [1], "names": None},
                         "episode_index": {"dtype": "int64", "shape": [1], "names": None},
                         "index": {"dtype": "int64", "shape": [1], "names": None},
                         "task_index": {"dtype": "int64", "shape": [1], "names": None}})
        info = {"codebase_version": CODEBASE_VERSION, "robot_type": robot_type, "total_episodes": len(names),
                "total_frames": total, "total_tasks": len(tasks), "chunks_size": 1000,
                "data_files_size_in_mb": 100, "video_files_size_in_mb": 200, "fps": int(fps),
                "splits": {"train": f"0:{len(names)}"}, "data_path": DATA_PATH, "video_path": VIDEO_PATH,
                "features": features}
        atomic_write_json(tmp / "meta" / "info.json", info, indent=4, sort_keys=False)
        stats = {k: _stats(v.reshape(len(v), -1)) for k, v in arrays.items()}
        for key, acc in img_acc.items():
            stats[key] = _image_stats(acc[0], acc[1], acc[2], acc[3], acc[4] * shapes[key][0] * shapes[key][1])
            stats[key]["count"] = [int(acc[4])]
        atomic_write_json(tmp / "meta" / "stats.json", stats, indent=4, sort_keys=False)
        _finish_dir(tmp, output)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        reader.close()
    return output


# ----------------------------------------------------------------------------------------------
# robomimic


def env_args(task: str, image_size: int | None) -> dict[str, Any]:
    """robomimic's ``env_args`` (``env_name``, ``type``, ``env_kwargs``) naming the r900ssl environment."""
    return {"env_name": ENV_IDS.get(task, task), "type": ROBOMIMIC_ENV_TYPE,
            "env_kwargs": {"image_size": image_size, "cameras": list(CAMERAS), "control_hz": CONTROL_HZ,
                           "package": "r900ssl", "make": "r900ssl.sim:make_env"}}


def write_robomimic(source: str | os.PathLike | Iterable[str | os.PathLike], output: str | os.PathLike,
                    val_fraction: float = 0.1, split_seed: int = 0, only_success: bool = False,
                    overwrite: bool = False) -> Path:
    """Write the episodes of ``source`` as one robomimic-layout HDF5 file (written aside, then renamed)."""
    if not 0.0 <= val_fraction < 1.0:
        raise DataError(f"val_fraction must be in [0, 1); found {val_fraction}")
    reader, names = _episodes(source, only_success)
    output = Path(output)
    if output.exists() and not overwrite:
        raise DataError(f"output {str(output)!r} exists; pass overwrite=true to replace it")
    output.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_sibling(output)  # h5py opens files by name, so no atomic_open here
    demos = [f"demo_{i}" for i in range(len(names))]
    n_val = 0 if val_fraction == 0 or len(names) < 2 else min(len(names) - 1, max(1, round(len(names) * val_fraction)))
    order = np.random.default_rng(split_seed).permutation(len(names))
    valid = sorted(order[:n_val].tolist())
    try:
        with h5py.File(tmp, "w") as f:
            data = f.create_group("data")
            total = 0
            image_size = None
            task = None
            for demo, name in zip(demos, names):
                ep = reader.load(name)
                n = len(ep)
                g = data.create_group(demo)
                fields = {f: getattr(ep, f) for f in ("top_rgb", "bottom_rgb") if getattr(ep, f) is not None}
                image_size = image_size or next((int(a.shape[1]) for a in fields.values()), None)
                fields["proprio"] = np.asarray(ep.proprio, np.float32)
                if ep.flags is not None:
                    fields["flags"] = np.asarray(ep.flags)
                for group, shift in (("obs", 0), ("next_obs", 1)):
                    obs = g.create_group(group)
                    for field, arr in fields.items():
                        arr = np.concatenate([arr[shift:], arr[len(arr) - shift:]]) if shift else arr
                        image = arr.ndim == 4
                        obs.create_dataset(field, data=arr, chunks=(1, *arr.shape[1:]) if image else None,
                                           compression="lzf" if image else None)
                g.create_dataset("actions", data=np.asarray(ep.actions, np.float32))
                success = bool(ep.attrs.get("success", False))
                rewards = np.zeros(n, np.float32)
                rewards[-1] = 1.0 if success else 0.0
                dones = np.zeros(n, np.int64)
                dones[-1] = 1
                g.create_dataset("rewards", data=rewards)
                g.create_dataset("dones", data=dones)
                g.attrs["num_samples"] = n
                g.attrs["r900ssl_name"] = name
                for k, v in ep.attrs.items():
                    g.attrs[k] = json.dumps(v) if k == "meta" else (np.asarray(v) if isinstance(v, (tuple, list)) else v)
                task = task or str(ep.attrs.get("task", ""))
                total += n
            data.attrs["total"] = total
            data.attrs["env_args"] = json.dumps(env_args(task or "stack_two_layer", image_size))
            mask = f.create_group("mask")
            is_valid = set(valid)
            mask.create_dataset("train", data=np.array([d for i, d in enumerate(demos) if i not in is_valid], dtype="S"))
            mask.create_dataset("valid", data=np.array([demos[i] for i in valid], dtype="S"))
        fsync_path(tmp)
        replace_durably(tmp, output)
    finally:
        reader.close()
        if os.path.exists(tmp):
            os.unlink(tmp)
    return output


EXPORT_FORMATS = ("lerobot", "robomimic")


def export_from_config(cfg) -> Path:
    """Export as a composed ``export`` config says (``python -m r900ssl.export``); returns the written path."""
    from omegaconf import OmegaConf

    inputs = OmegaConf.to_container(cfg.input) if OmegaConf.is_list(cfg.input) else str(cfg.input)
    if cfg.format == "lerobot":
        return write_lerobot(inputs, cfg.output, fps=int(cfg.lerobot.fps), cameras=list(cfg.lerobot.cameras),
                             only_success=bool(cfg.only_success), robot_type=str(cfg.lerobot.robot_type),
                             codec=str(cfg.lerobot.codec), overwrite=bool(cfg.overwrite))
    if cfg.format == "robomimic":
        return write_robomimic(inputs, cfg.output, val_fraction=float(cfg.robomimic.val_fraction),
                               split_seed=int(cfg.robomimic.split_seed), only_success=bool(cfg.only_success),
                               overwrite=bool(cfg.overwrite))
    raise unknown_choice("export format", str(cfg.format), EXPORT_FORMATS)
