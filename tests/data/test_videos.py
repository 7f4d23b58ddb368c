"""Videos written by the ffmpeg CLI (tests/data/fixtures, see its README): decoded frame counts and
timestamps equal ffprobe's, a cut file keeps its decoded frames, OpenCV is the fallback decoder."""

import json
import shutil
from pathlib import Path

import pytest

from r900ssl.data import sources
from r900ssl.data.loader import iter_tar_samples
from r900ssl.data.sharding import ShardingRun, ShardSettings
from r900ssl.data.sources import count_video_frames, discover, iter_frames

FIXTURES = Path(__file__).parent / "fixtures"
PROBED = json.loads((FIXTURES / "ffprobe.json").read_text())
VIDEOS = sorted(PROBED)

pytestmark = pytest.mark.skipif(sources.av is None, reason="PyAV is not installed")


@pytest.mark.parametrize("name", VIDEOS)
def test_decoded_frames_sizes_and_pts_equal_ffprobes(name):
    probed = PROBED[name]
    [source], skipped = discover(FIXTURES / name)
    assert not skipped
    status = {}
    frames = list(iter_frames(source, range(source.frames), status=status))
    assert status["decoded"] == len(frames) == probed["nb_read_frames"]
    assert [i for i, _, _ in frames] == list(range(len(frames)))
    assert {img.shape for _, img, _ in frames} == {(probed["height"], probed["width"], 3)}
    assert [t for _, _, t in frames] == pytest.approx(probed["pts_time"], abs=1e-6)
    assert count_video_frames(FIXTURES / name)[1] == probed["nb_read_frames"]


def test_vfr_mkv_is_whole_and_its_times_are_not_evenly_spaced():
    announced, decoded = count_video_frames(FIXTURES / "vfr.mkv")
    assert announced == decoded == 61  # OpenCV's CAP_PROP_FRAME_COUNT says 121 for this file
    gaps = {round(b - a, 3) for a, b in zip(PROBED["vfr.mkv"]["pts_time"], PROBED["vfr.mkv"]["pts_time"][1:])}
    assert len(gaps) > 2


def test_cut_file_is_truncated_with_both_counts():
    assert count_video_frames(FIXTURES / "cut.mp4") == (21, PROBED["cut.mp4"]["nb_read_frames"])
    status = {}
    [source], _ = discover(FIXTURES / "cut.mp4")
    assert len(list(iter_frames(source, [0, 5, 19], status=status))) == 3
    assert status == {"claimed": 21, "decoded": 20, "truncated": True}


def _shard_fixtures(tmp_path, strict=False):
    videos = tmp_path / "videos"
    videos.mkdir()
    for name in VIDEOS:
        shutil.copy(FIXTURES / name, videos / name)
    settings = ShardSettings(resize=None, frames_per_shard=40)
    return ShardingRun(videos, tmp_path / "out", settings, strict=strict, progress=False).run()


def test_sharding_keeps_every_decoded_frame_with_its_pts(tmp_path):
    index = _shard_fixtures(tmp_path)
    assert index["skipped"] == []
    assert index["truncated"] == [{"input": "videos/cut.mp4", "claimed": 21, "decoded": 20}]
    assert index["total_frames"] == sum(p["nb_read_frames"] for p in PROBED.values())
    times: dict[str, list[float]] = {}
    for shard in sorted((tmp_path / "out").glob("frames-*.tar")):
        for sample in iter_tar_samples(str(shard)):
            meta = json.loads(sample["json"])
            times.setdefault(Path(meta["source"]).name, []).append(meta["timestamp"])
    for name in VIDEOS:
        assert times[name] == pytest.approx(PROBED[name]["pts_time"], abs=1e-6)


def test_strict_skips_the_cut_file(tmp_path, caplog):
    with caplog.at_level("WARNING", logger="r900ssl"):
        index = _shard_fixtures(tmp_path, strict=True)
    reason = "truncated: decoded 20 of 21 frames (strict=true)"
    assert index["skipped"] == [{"input": "videos/cut.mp4", "reason": reason, "claimed": 21, "decoded": 20}]
    assert index["truncated"] == []
    assert index["total_frames"] == sum(p["nb_read_frames"] for n, p in PROBED.items() if n != "cut.mp4")
    sources = set()
    for shard in sorted((tmp_path / "out").glob("frames-*.tar")):
        sources |= {Path(json.loads(s["json"])["source"]).name for s in iter_tar_samples(str(shard))}
    assert sources == set(VIDEOS) - {"cut.mp4"}
    assert [r.getMessage() for r in caplog.records if "cut.mp4" in r.getMessage()] == [
        f"skipping videos/cut.mp4: {reason}"
    ]


def test_opencv_decodes_when_pyav_is_missing(monkeypatch):
    monkeypatch.setattr(sources, "av", None)
    [source], _ = discover(FIXTURES / "bframes.mp4")
    status = {}
    frames = list(iter_frames(source, range(source.frames), status=status))
    assert len(frames) == source.frames == PROBED["bframes.mp4"]["nb_read_frames"]
    assert status["truncated"] is False
    # without PyAV the count of a file without an index is OpenCV's estimate from the duration
    assert count_video_frames(FIXTURES / "vfr.mkv") == (121, 61)
