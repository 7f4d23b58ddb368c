import os

import numpy as np
import pytest
import torch

from r900ssl.data.loader import expand_shards, make_frame_loader
from r900ssl.data.shards import ShardWriter
from r900ssl.data.views import build_views
from r900ssl.errors import ConfigError, DataError


@pytest.fixture
def shard_dir(tmp_path):
    """8 shards x 5 frames of 40x48 px; frame i is filled with the value i."""
    out = tmp_path / "shards"
    with ShardWriter(out, frames_per_shard=5) as w:
        for i in range(40):
            w.add(np.full((40, 48, 3), 5 * i, np.uint8), {"source": "synthetic", "frame": i})
    return out


def small_moco(seed=0):
    cpu, _ = build_views("moco_v3", image_size=32, seed=seed)
    return cpu


def keys_of(loader):
    return [k for batch in loader for k in batch["key"]]


def test_two_view_batches_over_a_brace_pattern(shard_dir):
    pattern = str(shard_dir / "frames-{000000..000007}.tar")
    assert len(expand_shards(pattern)) == 8
    loader = make_frame_loader(pattern, small_moco(), batch_size=16, shuffle=0, with_meta=True)
    batches = list(loader)
    assert [len(b["key"]) for b in batches] == [16, 16, 8]
    v1, v2 = batches[0]["views"]
    assert v1.shape == v2.shape == (16, 3, 32, 32) and v1.dtype == torch.uint8
    assert batches[0]["meta"][3] == {
        "source": "synthetic",
        "frame": 3,
        "episode": None,
        "timestamp": None,
        "camera": None,
    }
    keys = [k for b in batches for k in b["key"]]
    assert len(set(keys)) == 40 and loader.corrupt == 0
    # Frame 20 was filled with 100: both views of it keep that value (crop/resize of a flat image).
    assert abs(float(batches[1]["views"][0][4].float().mean()) - 100) < 2


def test_single_view_transform_gives_one_view(shard_dir):
    cpu, _ = build_views("mae", image_size=24, seed=0)
    (views,) = [b["views"] for b in make_frame_loader(shard_dir, cpu, batch_size=40, shuffle=0)]
    assert len(views) == 1 and views[0].shape == (40, 3, 24, 24)


def test_two_ranks_x_two_workers_see_disjoint_complete_sets(shard_dir):
    seen: dict[tuple[int, int], set[str]] = {}
    for rank in range(2):
        loader = make_frame_loader(
            shard_dir, small_moco(), batch_size=3, shuffle=10, num_workers=2, rank=rank, world_size=2, seed=3
        )
        for batch in loader:
            seen.setdefault(tuple(batch["stream"]), set()).update(batch["key"])
    assert sorted(seen) == [(0, 0), (0, 1), (1, 0), (1, 1)]
    streams = list(seen.values())
    assert sum(len(s) for s in streams) == 40 and len(set().union(*streams)) == 40  # disjoint and complete
    assert all(len(s) == 10 for s in streams)  # 8 shards / 4 streams = 2 shards of 5 each


def test_fewer_shards_than_ranks_x_workers_is_an_error_not_a_hang(shard_dir):
    three = [str(shard_dir / f"frames-00000{i}.tar") for i in range(3)]
    with pytest.raises(
        DataError,
        match=r"^3 shards for 2 ranks x 2 workers = 4 streams: each stream needs at least one shard",
    ):
        make_frame_loader(three, small_moco(), batch_size=2, num_workers=2, rank=0, world_size=2)
    # Resampled (endless) streams draw shards at random, so they work with any count.
    loader = make_frame_loader(
        three, small_moco(), batch_size=4, num_workers=0, rank=1, world_size=2, resampled=True
    )
    it = iter(loader)
    keys = [k for _ in range(10) for k in next(it)["key"]]  # 40 samples from 15 frames: it wraps around
    assert len(keys) == 40 and set(keys) <= {f"00000{s}-00000{j}" for s in range(3) for j in range(5)}


def test_shuffle_is_seeded_and_changes_with_the_epoch(shard_dir):
    def order(seed, epoch=0):
        loader = make_frame_loader(shard_dir, small_moco(), batch_size=8, shuffle=16, seed=seed)
        loader.set_epoch(epoch)
        return keys_of(loader)

    a = order(0)
    assert a == order(0) and sorted(a) == sorted(order(1)) and len(set(a)) == 40
    assert a != order(1) and a != order(0, epoch=1)
    loader = make_frame_loader(shard_dir, small_moco(), batch_size=40, shuffle=16, seed=0)
    first, second = keys_of(loader), keys_of(loader)  # each pass is a new epoch
    assert first == a and second == order(0, epoch=1)


def test_same_seed_gives_same_views(tmp_path):
    rng = np.random.default_rng(0)
    with ShardWriter(tmp_path, frames_per_shard=4) as w:
        for _ in range(8):  # textured frames, so that different crops differ
            w.add(rng.integers(0, 256, (40, 48, 3), dtype=np.uint8), {})

    def views(seed):
        loader = make_frame_loader(tmp_path, small_moco(seed=seed), batch_size=8, shuffle=0, seed=seed)
        return next(iter(loader))["views"]

    a, b, c = views(0), views(0), views(1)
    assert all(torch.equal(x, y) for x, y in zip(a, b))
    assert not torch.equal(a[0], c[0])


def corrupt_member(shard):
    """Overwrite the JPEG bytes of the second sample, keeping the tar structure intact."""
    data = bytearray(shard.read_bytes())
    start = data.find(b"000000-000001.jpg")
    body = start + 512
    data[body : body + 400] = b"\x00" * 400
    shard.write_bytes(bytes(data))


def test_corrupt_member_is_skipped_and_counted(shard_dir, caplog):
    corrupt_member(shard_dir / "frames-000000.tar")
    loader = make_frame_loader(shard_dir, small_moco(), batch_size=7, shuffle=0)
    keys = keys_of(loader)
    assert len(keys) == 39 and "000000-000001" not in keys and loader.corrupt == 1
    assert "skipping sample 000000-000001 of" in caplog.text and "undecodable jpg" in caplog.text


def test_truncated_shard_counts_and_keeps_going(shard_dir):
    shard = shard_dir / "frames-000003.tar"
    shard.write_bytes(shard.read_bytes()[:3000])
    loader = make_frame_loader(shard_dir, small_moco(), batch_size=64, shuffle=0, num_workers=2)
    keys = keys_of(loader)
    assert 35 <= len(keys) < 40 and loader.corrupt >= 1
    assert {k for k in keys if not k.startswith("000003")} == {
        f"{s:06d}-{j:06d}" for s in range(8) if s != 3 for j in range(5)
    }


def test_bad_arguments(shard_dir, tmp_path):
    with pytest.raises(
        DataError, match=r"shard '.*frames-000008.tar' does not exist \(2 of 10 shards missing\)"
    ):
        make_frame_loader(str(shard_dir / "frames-{000000..000009}.tar"), small_moco(), batch_size=2)
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataError, match="shard directory '.*empty' holds no frames-\\*.tar shards"):
        make_frame_loader(tmp_path / "empty", small_moco(), batch_size=2)
    with pytest.raises(ConfigError, match="batch_size=0, expected a positive integer"):
        make_frame_loader(shard_dir, small_moco(), batch_size=0)
    with pytest.raises(ConfigError, match="rank=2 with world_size=2"):
        make_frame_loader(shard_dir, small_moco(), batch_size=2, rank=2, world_size=2)


def test_garbled_tar_header_is_counted_and_the_shard_abandoned(shard_dir):
    shard = shard_dir / "frames-000005.tar"
    data = bytearray(shard.read_bytes())
    start = data.find(b"000005-000002.jpg")
    data[start : start + 8] = b"garbage!"  # breaks the header checksum
    shard.write_bytes(bytes(data))
    loader = make_frame_loader(shard_dir, small_moco(), batch_size=64, shuffle=0)
    keys = keys_of(loader)
    assert loader.corrupt == 1 and sorted(k for k in keys if k.startswith("000005")) == [
        "000005-000000",
        "000005-000001",
    ]


def test_reads_tars_written_by_tarfile_with_long_names(tmp_path):
    import io
    import tarfile

    import cv2

    _, jpg = cv2.imencode(".jpg", np.zeros((8, 8, 3), np.uint8))
    path = tmp_path / "frames-000000.tar"
    with tarfile.open(path, "w", format=tarfile.PAX_FORMAT) as tar:
        for key in ["a" * 120, "short"]:
            for ext, data in (("jpg", jpg.tobytes()), ("json", b'{"frame": 1}')):
                info = tarfile.TarInfo(f"dir/{key}.{ext}")
                info.size = len(data)
                tar.addfile(info, io.BytesIO(data))
    cpu, _ = build_views("mae", image_size=8)
    loader = make_frame_loader(path, cpu, batch_size=4, shuffle=0, with_meta=True)
    (batch,) = list(loader)
    assert batch["key"] == ["a" * 120, "short"] and batch["meta"][0]["frame"] == 1 and loader.corrupt == 0


def _bad_shards(tmp_path):
    d = tmp_path / "bad"
    d.mkdir()
    (d / "frames-000000.tar").write_bytes(np.random.default_rng(0).bytes(100_000))
    (d / "frames-000001.tar").write_bytes(b"")
    return d


@pytest.mark.parametrize("resampled", [False, True])
@pytest.mark.parametrize("workers", [0, 1])
def test_shards_without_any_sample_fail_with_one_line_naming_them(tmp_path, caplog, resampled, workers):
    loader = make_frame_loader(
        _bad_shards(tmp_path), small_moco(), batch_size=2, num_workers=workers, resampled=resampled
    )
    with pytest.raises(DataError) as info:
        next(iter(loader.batches(0) if resampled else loader))
    message = str(info.value)
    assert "\n" not in message
    assert message == "0 samples from 2 shards: frames-000000.tar: not a tar file; frames-000001.tar: empty"
    if workers == 0:  # one warning per shard, not one per draw or sample
        assert caplog.text.count("skipping the rest of a shard") == 2


def test_endless_stream_over_bad_shards_fails_instead_of_looping(tmp_path):
    # two workers: each stream has one bad shard of its own and would otherwise cycle over it forever
    loader = make_frame_loader(_bad_shards(tmp_path), small_moco(), batch_size=2, shuffle=0, num_workers=2)
    with pytest.raises(DataError, match=r"^0 samples from 1 shard: frames-000000.tar: not a tar file$"):
        next(loader.batches(0))


def test_corrupt_samples_are_counted_in_each_batch(shard_dir):
    corrupt_member(shard_dir / "frames-000002.tar")
    loader = make_frame_loader(shard_dir, small_moco(), batch_size=8, shuffle=0)
    batches = list(loader)
    assert sum(b["skipped_samples"] for b in batches) == 1 == loader.corrupt
    assert [b["skipped_samples"] for b in batches] == [b["corrupt"] for b in batches]


def _fingerprint(batch):
    return batch["key"], [v.sum(dim=(1, 2, 3)).tolist() for v in batch["views"]]


@pytest.mark.parametrize(
    "workers,resampled,shuffle", [(0, False, 7), (2, False, 7), (2, True, 7), (0, True, 0), (2, False, 0)]
)
def test_batches_from_a_position_equal_the_uninterrupted_ones(shard_dir, workers, resampled, shuffle):
    def loader():
        return make_frame_loader(
            shard_dir,
            small_moco(),
            batch_size=3,
            shuffle=shuffle,
            num_workers=workers,
            resampled=resampled,
            drop_last=True,
        )

    it = loader().batches(0)
    reference = [_fingerprint(next(it)) for _ in range(30)]  # 90 samples: more than one epoch of 40
    assert len({tuple(k) for k, _ in reference}) > 1
    for position in (1, 5, 17):
        resumed = loader().batches(position)
        assert [_fingerprint(next(resumed)) for _ in range(30 - position)] == reference[position:]


class CallOnly:
    """A view transform without ``write_views``: the loader's generic collate (torch.stack)."""

    def __init__(self, inner):
        self.inner = inner

    def seed(self, seed):
        self.inner.seed(seed)

    def __call__(self, img):
        return self.inner(img)


@pytest.mark.parametrize("name", ["moco_v3", "mae"])
def test_batches_written_in_place_equal_the_stacked_ones(tmp_path, name):
    out = tmp_path / "textured"
    rng = np.random.default_rng(0)
    with ShardWriter(out, frames_per_shard=7) as w:
        for i in range(20):
            w.add(rng.integers(0, 256, (40, 52, 3), dtype=np.uint8), {"source": "synthetic", "frame": i})
    fast, _ = build_views(name, image_size=24, seed=1)
    slow, _ = build_views(name, image_size=24, seed=1)
    a = list(make_frame_loader(out, fast, batch_size=6, shuffle=5, seed=2))
    b = list(make_frame_loader(out, CallOnly(slow), batch_size=6, shuffle=5, seed=2))
    assert [x["key"] for x in a] == [y["key"] for y in b] and [len(x["key"]) for x in a] == [6, 6, 6, 2]
    for x, y in zip(a, b):
        assert len(x["views"]) == len(y["views"])
        for u, v in zip(x["views"], y["views"]):
            assert u.dtype == torch.uint8 and u.is_contiguous() and u.shape == v.shape
            assert torch.equal(u, v)


def _plain(sample):
    """A sample (or read error) with its members as bytes, comparable whatever read it."""
    if isinstance(sample, Exception):
        return ("error", str(sample))
    return {k: bytes(v) if isinstance(v, memoryview) else v for k, v in sample.items()}


def test_mapped_shards_hand_out_views_and_read_alike_when_copied(shard_dir, monkeypatch):
    from r900ssl.data import loader as loader_mod

    cut = shard_dir / "frames-000003.tar"
    cut.write_bytes(cut.read_bytes()[:3000])
    garbled = shard_dir / "frames-000005.tar"
    data = bytearray(garbled.read_bytes())
    start = data.find(b"000005-000002.jpg")
    data[start : start + 8] = b"garbage!"
    garbled.write_bytes(bytes(data))
    (shard_dir / "frames-000008.tar").write_bytes(b"")
    shards = sorted(str(p) for p in shard_dir.glob("frames-*.tar"))

    mapped = [s for shard in shards for s in loader_mod.iter_tar_samples(shard)]
    good = [s for s in mapped if not isinstance(s, Exception)]
    assert all(isinstance(s["jpg"], memoryview) and s["jpg"].readonly for s in good)
    assert all(isinstance(s["json"], bytes) for s in good)
    monkeypatch.setattr(loader_mod, "MAX_MAPPED_SHARDS", 0)
    copied = [s for shard in shards for s in loader_mod.iter_tar_samples(shard)]
    assert all(isinstance(s["jpg"], bytes) for s in copied if not isinstance(s, Exception))
    assert [_plain(s) for s in mapped] == [_plain(s) for s in copied]
    reasons = [s.reason for s in mapped if isinstance(s, Exception)]
    assert reasons == [
        "unexpected end of file (no end-of-archive marker)",
        "bad tar header checksum at byte 5120",
        "empty",
    ]
    assert len(good) == 40 - 4 - 3  # shard 3 keeps its first sample, shard 5 its first two


def test_a_mapped_shard_stays_readable_while_its_samples_live_and_is_released_after(shard_dir, monkeypatch):
    import gc

    from r900ssl.data import loader as loader_mod

    monkeypatch.setattr(loader_mod, "MAX_MAPPED_SHARDS", 2)
    gc.collect()
    assert len(loader_mod._MAPPED) == 0
    held = [list(loader_mod.iter_tar_samples(str(shard_dir / f"frames-00000{i}.tar"))) for i in range(3)]
    kinds = [type(samples[0]["jpg"]) for samples in held]
    assert kinds == [memoryview, memoryview, bytes]  # past the cap, shards are read by copy
    img = loader_mod.decode_jpeg_rgb(held[1][4]["jpg"])  # decoded from the map after its file was closed
    assert img.shape == (40, 48, 3) and abs(int(img.mean()) - 5 * 9) <= 1
    del held
    gc.collect()
    assert len(loader_mod._MAPPED) == 0


def test_the_loader_gives_the_same_batches_from_mapped_and_copied_shards(shard_dir, monkeypatch):
    from r900ssl.data import loader as loader_mod

    def fingerprints():
        loader = make_frame_loader(shard_dir, small_moco(seed=4), batch_size=6, shuffle=9, seed=1)
        return [_fingerprint(b) for b in loader]

    mapped = fingerprints()
    monkeypatch.setattr(loader_mod, "RELEASE_BYTES", 4096)  # maps released at every other member
    assert fingerprints() == mapped
    monkeypatch.setattr(loader_mod, "MAX_MAPPED_SHARDS", 0)
    assert fingerprints() == mapped


def test_header_sum_is_the_byte_sum():
    from r900ssl.data.loader import _header_sum

    rng = np.random.default_rng(0)
    headers = [bytes(512), b"\xff" * 512] + [rng.bytes(512) for _ in range(200)]
    assert [_header_sum(h) for h in headers] == [sum(h) for h in headers]


def test_jpeg_markers_are_checked_on_views_too():
    from r900ssl.data.loader import _looks_like_jpeg

    for data in (b"\xff\xd8abc\xff\xd9", b"\xff\xd8abc\xff\xd9\0\0"):
        assert _looks_like_jpeg(data) and _looks_like_jpeg(memoryview(data))
    for data in (b"\xff\xd8abc", b"abc\xff\xd9"):
        assert not _looks_like_jpeg(data) and not _looks_like_jpeg(memoryview(data))


def _mapped_rss_kb(path):
    """Resident kB of this process's maps of ``path`` (from /proc/self/smaps)."""
    total, inside = 0, False
    with open("/proc/self/smaps") as f:
        for line in f:
            head = line.split()
            if head and "-" in head[0] and len(head) >= 5 and ":" not in head[0]:  # a map's first line
                inside = line.rstrip("\n").endswith(str(path))
            elif inside and head[0] == "Rss:":
                total += int(head[1])
    return total


@pytest.mark.skipif(not os.path.exists("/proc/self/smaps"), reason="needs Linux /proc/self/smaps")
def test_released_maps_leave_the_resident_set_and_stay_readable(shard_dir, monkeypatch):
    from r900ssl.data import loader as loader_mod

    path = shard_dir / "frames-000002.tar"
    held = list(loader_mod.iter_tar_samples(str(path)))
    before = [loader_mod.decode_jpeg_rgb(s["jpg"]) for s in held]
    assert _mapped_rss_kb(path) > 0
    loader_mod._release_maps()
    assert _mapped_rss_kb(path) == 0
    after = [loader_mod.decode_jpeg_rgb(s["jpg"]) for s in held]  # mapped in again from the page cache
    assert all(np.array_equal(a, b) for a, b in zip(before, after)) and _mapped_rss_kb(path) > 0
    # reading a shard releases every live map each RELEASE_BYTES
    monkeypatch.setattr(loader_mod, "RELEASE_BYTES", 4096)
    list(loader_mod.iter_tar_samples(str(shard_dir / "frames-000003.tar")))
    assert _mapped_rss_kb(path) == 0
