"""Small LeRobot (v2.1, v3.0) and robomimic datasets written straight from their documented layouts.

Written here with pyarrow, PyAV and h5py, not with r900ssl's exporter, so the readers are checked
against the layouts themselves. Sources of the layouts:

- LeRobot v2.1: huggingface/lerobot ``lerobot/common/datasets/utils.py`` at codebase_version v2.1
  (``DEFAULT_PARQUET_PATH = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"``,
  ``DEFAULT_VIDEO_PATH = "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"``,
  ``meta/episodes.jsonl`` rows ``{"episode_index", "tasks", "length"}``, ``meta/tasks.jsonl``).
- LeRobot v3.0: huggingface/lerobot 0.4.4 ``lerobot/datasets/utils.py`` (``DEFAULT_DATA_PATH``,
  ``DEFAULT_VIDEO_PATH``, ``DEFAULT_EPISODES_PATH``, ``create_empty_dataset_info``) and
  ``lerobot_dataset.py`` (``save_episode``: episode rows with ``data/chunk_index``, ``data/file_index``,
  ``dataset_from_index``, ``dataset_to_index``, ``videos/<key>/{chunk_index, file_index, from_timestamp,
  to_timestamp}``; episodes appended to one video file, ``from_timestamp`` = the file's duration so far).
- robomimic: ARISE-Initiative/robomimic ``docs/datasets/overview.md`` (``data/demo_<i>/obs/<key>``,
  ``actions``, ``rewards``, ``dones``, ``num_samples``, ``data.attrs["env_args"]``, ``mask/<filter>``).
"""

from __future__ import annotations

import json
from pathlib import Path

import av
import h5py
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

FPS = 10
CAMERA = "observation.images.front"


def frame_image(k: int, hw=(32, 48)) -> np.ndarray:
    """Frame ``k`` of a dataset: flat grey level 10 * k (mod 250), so the order survives lossy video."""
    return np.full((*hw, 3), (10 * k) % 250, np.uint8)


def episode_arrays(lengths, state_dim=6, action_dim=7, seed=0):
    g = np.random.default_rng(seed)
    return [{"state": g.standard_normal((n, state_dim)).astype(np.float32),
             "action": g.standard_normal((n, action_dim)).astype(np.float32)} for n in lengths]


def _features(state_dim, action_dim, hw):
    return {
        CAMERA: {"dtype": "video", "shape": [hw[0], hw[1], 3], "names": ["height", "width", "channels"],
                 "info": {"video.fps": FPS, "video.codec": "h264", "video.pix_fmt": "yuv420p"}},
        "observation.state": {"dtype": "float32", "shape": [state_dim], "names": None},
        "action": {"dtype": "float32", "shape": [action_dim], "names": None},
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        "frame_index": {"dtype": "int64", "shape": [1], "names": None},
        "episode_index": {"dtype": "int64", "shape": [1], "names": None},
        "index": {"dtype": "int64", "shape": [1], "names": None},
        "task_index": {"dtype": "int64", "shape": [1], "names": None},
    }


def _write_video(path: Path, images) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with av.open(str(path), "w") as c:
        s = c.add_stream("libx264", rate=FPS)
        s.height, s.width = images[0].shape[:2]
        s.pix_fmt = "yuv420p"
        for img in images:
            for p in s.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                c.mux(p)
        for p in s.encode():
            c.mux(p)


def _table(ep, episode_index, start, task_index=0):
    n = len(ep["action"])
    return {
        "observation.state": pa.FixedSizeListArray.from_arrays(pa.array(ep["state"].reshape(-1)), ep["state"].shape[1]),
        "action": pa.FixedSizeListArray.from_arrays(pa.array(ep["action"].reshape(-1)), ep["action"].shape[1]),
        "timestamp": pa.array((np.arange(n) / FPS).astype(np.float32)),
        "frame_index": pa.array(np.arange(n, dtype=np.int64)),
        "episode_index": pa.array(np.full(n, episode_index, np.int64)),
        "index": pa.array(np.arange(start, start + n, dtype=np.int64)),
        "task_index": pa.array(np.full(n, task_index, np.int64)),
    }


def _info(version, episodes, data_path, video_path, hw):
    return {"codebase_version": version, "robot_type": "so100", "total_episodes": len(episodes),
            "total_frames": int(sum(len(e["action"]) for e in episodes)), "total_tasks": 1, "chunks_size": 1000,
            "fps": FPS, "splits": {"train": f"0:{len(episodes)}"}, "data_path": data_path, "video_path": video_path,
            "features": _features(episodes[0]["state"].shape[1], episodes[0]["action"].shape[1], hw)}


def write_lerobot_v21(root: Path, episodes, hw=(32, 48)) -> Path:
    root.mkdir(parents=True)
    data_path = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"
    video_path = "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"
    (root / "meta").mkdir()
    (root / "meta" / "info.json").write_text(json.dumps(_info("v2.1", episodes, data_path, video_path, hw)))
    (root / "meta" / "tasks.jsonl").write_text(json.dumps({"task_index": 0, "task": "pick the cube"}) + "\n")
    lines, start = [], 0
    for e, ep in enumerate(episodes):
        n = len(ep["action"])
        lines.append(json.dumps({"episode_index": e, "tasks": ["pick the cube"], "length": n}))
        p = root / data_path.format(episode_chunk=0, episode_index=e)
        p.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.table(_table(ep, e, start)), p)
        _write_video(root / video_path.format(episode_chunk=0, video_key=CAMERA, episode_index=e),
                     [frame_image(start + i, hw) for i in range(n)])
        start += n
    (root / "meta" / "episodes.jsonl").write_text("\n".join(lines) + "\n")
    return root


def write_lerobot_v30(root: Path, episodes, hw=(32, 48)) -> Path:
    root.mkdir(parents=True)
    data_path = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    video_path = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    (root / "meta").mkdir()
    info = _info("v3.0", episodes, data_path, video_path, hw)
    info.update(data_files_size_in_mb=100, video_files_size_in_mb=200)
    (root / "meta" / "info.json").write_text(json.dumps(info))
    tables, rows, images, start = [], [], [], 0
    for e, ep in enumerate(episodes):
        n = len(ep["action"])
        tables.append(pa.table(_table(ep, e, start)))
        rows.append({"episode_index": e, "tasks": ["pick the cube"], "length": n,
                     "data/chunk_index": 0, "data/file_index": 0,
                     "dataset_from_index": start, "dataset_to_index": start + n,
                     f"videos/{CAMERA}/chunk_index": 0, f"videos/{CAMERA}/file_index": 0,
                     f"videos/{CAMERA}/from_timestamp": start / FPS, f"videos/{CAMERA}/to_timestamp": (start + n) / FPS,
                     "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0})
        images += [frame_image(start + i, hw) for i in range(n)]
        start += n
    p = root / data_path.format(chunk_index=0, file_index=0)
    p.parent.mkdir(parents=True)
    pq.write_table(pa.concat_tables(tables), p)
    ep_file = root / "meta/episodes/chunk-000/file-000.parquet"
    ep_file.parent.mkdir(parents=True)
    pq.write_table(pa.Table.from_pylist(rows), ep_file)
    _write_video(root / video_path.format(video_key=CAMERA, chunk_index=0, file_index=0), images)
    return root


def write_robomimic(path: Path, lengths=(8, 6, 7, 5), action_dim=7, hw=(32, 32), valid=("demo_1",)) -> Path:
    """A robomimic image file: agentview_image + robot0_eye_in_hand_image, eef pos/quat + gripper qpos,
    7-D actions, rewards, dones, mask/train and mask/valid. Demo names deliberately out of order."""
    g = np.random.default_rng(3)
    names = [f"demo_{i}" for i in range(len(lengths))]
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        total = 0
        for name, n in sorted(zip(names, lengths), key=lambda t: t[0], reverse=True):
            k = int(name[5:])
            grp = data.create_group(name)
            obs = grp.create_group("obs")
            offset = sum(lengths[:k])
            obs["agentview_image"] = np.stack([frame_image(offset + i, hw) for i in range(n)])
            obs["robot0_eye_in_hand_image"] = np.zeros((n, *hw, 3), np.uint8)
            obs["robot0_eef_pos"] = g.standard_normal((n, 3))
            obs["robot0_eef_quat"] = g.standard_normal((n, 4))
            obs["robot0_gripper_qpos"] = g.standard_normal((n, 2))
            obs["object"] = g.standard_normal((n, 10))
            grp["actions"] = g.uniform(-1, 1, (n, action_dim))
            grp["rewards"] = np.zeros(n)
            grp["dones"] = np.zeros(n, np.int64)
            grp.attrs["num_samples"] = n
            total += n
        data.attrs["total"] = total
        data.attrs["env_args"] = json.dumps({"env_name": "Lift", "type": 1, "env_kwargs": {}})
        f["mask/valid"] = np.array(list(valid), dtype="S")
        f["mask/train"] = np.array([x for x in names if x not in valid], dtype="S")
    return path
