"""LeRobot datasets in (v2.1, v3.0 fixtures written from the documented layouts) and out (v3.0 export).

``lerobot`` itself (0.4.4 on the package index) needs datasets, accelerate, torchcodec, rerun-sdk and
av<16, so it is not a dev dependency; the fixtures in foreign_layouts.py follow LeRobot's own layout
definitions (sources named there) and the export is checked against the same definitions."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from r900ssl.data.episodes import EpisodeReader
from r900ssl.data.lerobot import LeRobotFolder, decode_at
from r900ssl.errors import DataError
from tests._helpers.datatools import make_episode_file
from tests._helpers.foreign_layouts import (
    CAMERA,
    FPS,
    episode_arrays,
    frame_image,
    write_lerobot_v21,
    write_lerobot_v30,
)


def _grey(img):
    return float(np.asarray(img, np.float64).mean())


@pytest.mark.parametrize("writer", [write_lerobot_v21, write_lerobot_v30], ids=["v2.1", "v3.0"])
def test_reader_gives_the_stored_steps_and_the_frames_at_their_timestamps(tmp_path, writer):
    episodes = episode_arrays([7, 5, 6])
    ds = LeRobotFolder(writer(tmp_path / "ds", episodes))
    assert ds.camera_keys == [CAMERA] and ds.fps == FPS and [e.length for e in ds.episodes] == [7, 5, 6]
    start = 0
    for e, ep in enumerate(episodes):
        np.testing.assert_array_equal(ds.column(e, "action"), ep["action"])
        np.testing.assert_array_equal(ds.column(e, "observation.state"), ep["state"])
        assert ds.timestamps(e).tolist() == (np.arange(len(ep["action"])) / FPS).astype(np.float32).tolist()
        frames = ds.frames(e, CAMERA)
        assert frames.shape == (len(ep["action"]), 32, 48, 3)
        # Each frame is the one stored at from_timestamp + timestamp: grey 10 * (global frame index).
        expected = [_grey(frame_image(start + i)) for i in range(len(frames))]
        assert np.abs(np.array([_grey(f) for f in frames]) - expected).max() < 2.0
        start += len(frames)


def test_a_subset_of_frames_and_a_far_timestamp(tmp_path):
    ds = LeRobotFolder(write_lerobot_v30(tmp_path / "ds", episode_arrays([7, 5])))
    got = [(i, _grey(img)) for i, img, _ in ds.iter_frames(1, CAMERA, [4, 0, 2])]
    assert [i for i, _ in got] == [0, 2, 4]
    assert np.abs(np.array([g for _, g in got]) - [70, 90, 110]).max() < 2.0  # episode 1 starts at frame 7
    video = str(ds.episodes[0].videos[CAMERA].path)
    with pytest.raises(DataError, match="farther than tolerance_s"):
        list(decode_at(video, [0.25]))  # between frames 2 and 3


def test_unknown_camera_column_and_version_are_one_line_errors(tmp_path):
    root = write_lerobot_v30(tmp_path / "ds", episode_arrays([3]))
    ds = LeRobotFolder(root)
    with pytest.raises(Exception, match="unknown LeRobot camera 'observation.images.side'"):
        ds.frames(0, "observation.images.side")
    with pytest.raises(Exception, match="unknown LeRobot column 'act'"):
        ds.column(0, "act")
    info = json.loads((root / "meta/info.json").read_text())
    (root / "meta/info.json").write_text(json.dumps({**info, "codebase_version": "v1.6"}))
    with pytest.raises(DataError, match="codebase_version 'v1.6'; expected one of v2.1, v3.0"):
        LeRobotFolder(root)


def test_shard_reads_a_lerobot_folder_by_camera_key(tmp_path):
    import tarfile

    from r900ssl.data.sharding import ShardingRun, ShardSettings

    root = write_lerobot_v30(tmp_path / "ds", episode_arrays([7, 5]))
    index = ShardingRun(str(root), str(tmp_path / "shards"), ShardSettings(camera=CAMERA, resize=None)).run()
    assert index["total_frames"] == 12
    with tarfile.open(tmp_path / "shards" / "frames-000000.tar") as tar:
        metas = [json.load(tar.extractfile(m)) for m in tar.getmembers() if m.name.endswith(".json")]
    assert [(m["episode"], m["frame"]) for m in metas] == [("episode_000000", i) for i in range(7)] + [
        ("episode_000001", i) for i in range(5)]
    assert [m["timestamp"] for m in metas[7:]] == [round(float(np.float32(i / FPS)), 6) for i in range(5)]
    assert {m["camera"] for m in metas} == {CAMERA} and metas[0]["source"] == "ds"


def test_export_writes_a_v30_dataset_that_reads_back_to_the_value(tmp_path):
    from r900ssl.data.export import write_lerobot

    src = make_episode_file(tmp_path / "eps.hdf5", lengths=(6, 4), hw=(32, 32))
    out = write_lerobot(src, tmp_path / "lr")
    info = json.loads((out / "meta/info.json").read_text())
    assert (info["codebase_version"], info["fps"], info["total_episodes"], info["total_frames"]) == ("v3.0", 10, 2, 10)
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert info["video_path"] == "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    assert set(info["features"]) >= {"observation.images.top", "observation.images.bottom", "observation.state",
                                     "action", "timestamp", "frame_index", "episode_index", "index", "task_index"}
    eps = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [(r["dataset_from_index"], r["dataset_to_index"]) for r in eps] == [(0, 6), (6, 10)]
    assert [r["videos/observation.images.top/from_timestamp"] for r in eps] == [0.0, 0.6]
    assert json.loads(eps[1]["r900ssl/attrs"])["success"] is True
    tasks = pq.read_table(out / "meta/tasks.parquet")
    assert tasks.column("task").to_pylist() == ["push"] and b"pandas" in tasks.schema.metadata
    stats = json.loads((out / "meta/stats.json").read_text())
    assert np.array(stats["observation.images.top"]["mean"]).shape == (3, 1, 1)

    ds = LeRobotFolder(out)
    reader = EpisodeReader(src)
    for e, name in enumerate(reader.names()):
        ep = reader.load(name)
        np.testing.assert_array_equal(ds.column(e, "action"), ep.actions)
        np.testing.assert_array_equal(ds.column(e, "observation.state"), ep.proprio)
        assert ds.timestamps(e).tolist() == (np.arange(len(ep)) / 10).astype(np.float32).tolist()
        top = ds.frames(e, "observation.images.top")
        assert top.shape == ep.top_rgb.shape and np.abs(top.astype(int) - ep.top_rgb).max() <= 3
        assert ds.frames(e, "observation.images.bottom").shape == ep.bottom_rgb.shape
    with pytest.raises(DataError, match="exists; pass overwrite=true"):
        write_lerobot(src, out)


def test_export_cli_writes_labels_and_flags_that_train_policy_reads(tmp_path):
    from hydra import compose, initialize_config_dir

    from r900ssl.cli import CONFIG_DIR
    from r900ssl.data.episodes import Episode, EpisodeWriter
    from r900ssl.data.export import export_from_config
    from r900ssl.policies.dataset import DemoDataset

    g = np.random.default_rng(0)
    with EpisodeWriter(tmp_path / "s1.hdf5") as w:
        for k, n in enumerate((5, 3)):
            w.write(Episode(name=f"S1_{k:06d}", top_rgb=g.integers(0, 255, (n, 16, 16, 3), dtype=np.uint8),
                            proprio=g.standard_normal((n, 5)).astype(np.float32),
                            actions=g.standard_normal((n, 5)).astype(np.float32),
                            flags=(g.random((n, 3)) > 0.5).astype(np.uint8),
                            attrs={"success": bool(k), "task": "stack_two_layer", "subtask": "grasp", "stage": "S1",
                                   "seed": k, "green_start": (0.0, 0.0, 0.005), "red_start": (0.03, 0.0, 0.005)}))
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
        cfg = compose("export", overrides=["format=lerobot", f"input={tmp_path / 's1.hdf5'}",
                                           f"output={tmp_path / 'out'}"])
    out = export_from_config(cfg)
    info = json.loads((out / "meta/info.json").read_text())
    assert info["features"]["observation.flags"]["names"] == ["grasped", "placed", "stacked"]
    assert "observation.images.bottom" not in info["features"]  # not stored, not exported
    eps = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    labels = [json.loads(r["r900ssl/attrs"]) for r in eps]
    assert [(a["stage"], a["success"], a["red_start"]) for a in labels] == [
        ("S1", False, [0.03, 0.0, 0.005]), ("S1", True, [0.03, 0.0, 0.005])]
    ds = DemoDataset(out, only_success=False)  # auto: LeRobot; [observation.state] and action are the defaults
    reader = EpisodeReader(tmp_path / "s1.hdf5")
    np.testing.assert_array_equal(ds.episodes[1].actions, reader.load("S1_000001").actions)
    np.testing.assert_array_equal(LeRobotFolder(out).column(0, "observation.flags"),
                                  reader.load("S1_000000").flags.astype(np.float32))
    assert ds.frames(0).shape == (5, 16, 16, 3)
    # the labels come back with the episodes: only_success drops the failed one
    assert [(e.attrs["stage"], e.attrs["success"], e.attrs["green_start"]) for e in ds.episodes] == [
        ("S1", False, [0.0, 0.0, 0.005]), ("S1", True, [0.0, 0.0, 0.005])]  # fmt: skip
    assert len(DemoDataset(out, only_success=True).episodes) == 1


def test_a_short_video_is_skipped_by_the_sharding_run(tmp_path):
    from r900ssl.data.sharding import ShardingRun, ShardSettings
    from tests._helpers.foreign_layouts import _write_video

    root = write_lerobot_v30(tmp_path / "ds", episode_arrays([7, 5]))
    _write_video(root / f"videos/{CAMERA}/chunk-000/file-000.mp4", [frame_image(i) for i in range(9)])
    index = ShardingRun(str(root), str(tmp_path / "shards"), ShardSettings(camera=CAMERA, resize=None)).run()
    assert index["total_frames"] == 7 and len(index["skipped"]) == 1
    assert "no frame near" in index["skipped"][0]["reason"] or "tolerance" in index["skipped"][0]["reason"]
