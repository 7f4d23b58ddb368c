import hashlib
import json
import os
import tarfile
from pathlib import Path

import cv2
import numpy as np
import pytest
import webdataset as wds

from r900ssl.data.shards import ShardWriter, read_index, write_index
from r900ssl.errors import ConfigError, DataError


def frames(n, hw=(24, 32), seed=0):
    rng = np.random.default_rng(seed)
    # Smooth images, so that JPEG keeps them close to the original.
    base = rng.integers(0, 256, (n, 3, 4, 3), dtype=np.uint8)
    return [cv2.resize(b, hw[::-1], interpolation=cv2.INTER_LINEAR) for b in base]


def write(out, imgs, **kw):
    with ShardWriter(out, **kw) as w:
        for i, img in enumerate(imgs):
            w.add(img, {"source": "sim/push", "episode": "ep_0", "frame": i, "timestamp": i / 10})
    return w.shards


def test_round_trip_through_webdataset(tmp_path):
    imgs = frames(7)
    shards = write(tmp_path, imgs, frames_per_shard=3)
    assert [s.name for s in shards] == ["frames-000000.tar", "frames-000001.tar", "frames-000002.tar"]
    assert [s.frames for s in shards] == [3, 3, 1]
    assert sorted(os.listdir(tmp_path)) == [s.name for s in shards]  # no partial left
    ds = wds.WebDataset([s.path for s in shards], shardshuffle=False).decode("rgb8").to_tuple("jpg", "json")
    got = list(ds)
    assert len(got) == 7
    for i, (img, meta) in enumerate(got):
        assert img.shape == (24, 32, 3)
        assert np.abs(img.astype(int) - imgs[i].astype(int)).mean() < 4  # JPEG q90, RGB order kept
        assert meta == {
            "source": "sim/push",
            "episode": "ep_0",
            "frame": i,
            "timestamp": i / 10,
            "camera": None,
        }
    for s in shards:
        assert hashlib.sha256(Path(s.path).read_bytes()).hexdigest() == s.sha256
        assert os.path.getsize(s.path) == s.bytes and s.bytes % 10240 == 0


def test_same_input_gives_byte_identical_shards_with_fixed_headers(tmp_path):
    a = write(tmp_path / "a", frames(5), frames_per_shard=4)
    os.utime(tmp_path, (0, 0))
    b = write(tmp_path / "b", frames(5), frames_per_shard=4)
    assert [s.sha256 for s in a] == [s.sha256 for s in b]
    with tarfile.open(a[0].path) as tar:
        members = tar.getmembers()
    assert [m.name for m in members[:2]] == ["000000-000000.jpg", "000000-000000.json"]
    assert {(m.mtime, m.uid, m.gid, m.uname, m.gname, m.mode) for m in members} == {
        (1577836800, 0, 0, "", "", 0o644)
    }
    c = write(tmp_path / "c", frames(5), frames_per_shard=4, jpeg_quality=50)
    assert c[0].sha256 != a[0].sha256


def test_start_shard_and_partial_name(tmp_path):
    w = ShardWriter(tmp_path, frames_per_shard=10, start_shard=5)
    w.add(frames(1)[0], {"frame": 0})
    assert os.listdir(tmp_path) == [".frames-000005.tar.partial"]
    w.close()
    assert os.listdir(tmp_path) == ["frames-000005.tar"]


def test_exception_removes_only_the_partial_shard(tmp_path):
    with pytest.raises(RuntimeError), ShardWriter(tmp_path, frames_per_shard=2) as w:
        for img in frames(3):
            w.add(img, {})
        raise RuntimeError("boom")
    assert os.listdir(tmp_path) == ["frames-000000.tar"]


def test_existing_shard_is_never_overwritten(tmp_path):
    write(tmp_path, frames(2), frames_per_shard=2)
    before = (tmp_path / "frames-000000.tar").read_bytes()
    with pytest.raises(
        DataError, match="frames-000000.tar' already exists; completed shards are never rewritten"
    ):
        write(tmp_path, frames(2), frames_per_shard=2)
    assert (tmp_path / "frames-000000.tar").read_bytes() == before


@pytest.mark.parametrize(
    "img, message",
    [
        (np.zeros((4, 4), np.uint8), r"frame has shape \(4, 4\), expected \(H, W, 3\)"),
        (np.zeros((4, 4, 4), np.uint8), r"frame has shape \(4, 4, 4\), expected \(H, W, 3\)"),
        (np.zeros((4, 4, 3), np.float32), "frame has dtype float32, expected uint8"),
        ([[0, 0, 0]], "frame is a list, expected an"),
    ],
)
def test_bad_frames(tmp_path, img, message):
    with pytest.raises(DataError, match=message), ShardWriter(tmp_path) as w:
        w.add(img, {})


def test_bad_settings_and_metadata(tmp_path):
    with pytest.raises(ConfigError, match="jpeg_quality=0, expected an integer in 1..100"):
        ShardWriter(tmp_path, jpeg_quality=0)
    with pytest.raises(ConfigError, match="frames_per_shard=0, expected a positive integer"):
        ShardWriter(tmp_path, frames_per_shard=0)
    with pytest.raises(DataError, match="is not JSON-serialisable"), ShardWriter(tmp_path) as w:
        w.add(frames(1)[0], {"frame": object()})


def test_index_round_trip(tmp_path):
    shards = write(tmp_path, frames(3), frames_per_shard=2)
    write_index(tmp_path, shards, config={"stride": 1}, skipped=[{"input": "x.mp4", "reason": "corrupt"}])
    index = read_index(tmp_path)
    assert index["total_frames"] == 3 and [s["frames"] for s in index["shards"]] == [2, 1]
    assert index["skipped"][0]["input"] == "x.mp4" and index["config"] == {"stride": 1}
    assert json.loads((tmp_path / "index.json").read_text())["shards"][0]["sha256"] == shards[0].sha256


@pytest.mark.parametrize(
    "name", ["000000-000001.jpg", "a.json", "x" * 99, "dir/ü.jpg", "d" * 60 + "/" + "k" * 60]
)
@pytest.mark.parametrize("size", [0, 1, 511, 512, 513, 45000])
def test_tar_member_is_tarfiles_ustar_member(name, size):
    """The directly built header is byte for byte what tarfile writes (so shards keep their sha256)."""
    from r900ssl.data.shards import TAR_MODE, TAR_MTIME, sample_bytes, sample_parts, tar_member

    data = np.random.default_rng(size).integers(0, 256, size, dtype=np.uint8).tobytes()
    info = tarfile.TarInfo(name)
    info.size, info.mtime, info.mode, info.uid, info.gid, info.uname, info.gname = (
        size,
        TAR_MTIME,
        TAR_MODE,
        0,
        0,
        "",
        "",
    )
    want = info.tobuf(format=tarfile.USTAR_FORMAT, encoding="utf-8", errors="strict")
    assert tar_member(name, data) == want + data + bytes((-size) % 512)
    assert b"".join(sample_parts("k", data, {"frame": 1})) == sample_bytes("k", data, {"frame": 1})
