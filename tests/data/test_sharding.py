import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import webdataset as wds

from r900ssl.data.sharding import ShardingRun, ShardSettings, make_plan
from r900ssl.data.shards import read_index, sha256_file
from r900ssl.errors import ConfigError, DataError
from tests._helpers.datatools import make_video


def shard(inputs, out, workers=1, part="0/1", strict=False, **settings):
    settings.setdefault("frames_per_shard", 10)
    settings.setdefault("resize", 24)
    return ShardingRun(
        inputs, out, ShardSettings(**settings), workers=workers, part=part, strict=strict, progress=False
    ).run()


def samples(out):
    tars = sorted(str(p) for p in Path(out).glob("frames-*.tar"))
    ds = wds.WebDataset(tars, shardshuffle=False).decode("rgb8").to_tuple("__key__", "jpg", "json")
    return list(ds)


def shard_bytes(out):
    return {p.name: p.read_bytes() for p in sorted(Path(out).glob("frames-*.tar"))}


def test_round_trip_all_source_kinds(inputs, tmp_path):
    index = shard(inputs, tmp_path / "out")
    got = samples(tmp_path / "out")
    assert index["total_frames"] == len(got) == 25 + 13 + 6 + 4 + 7
    assert [s["frames"] for s in index["shards"]] == [10, 10, 10, 10, 10, 5]
    keys = [k for k, _, _ in got]
    assert len(set(keys)) == len(keys)
    sources = [(m["source"], m["episode"]) for _, _, m in got]
    assert sources[0] == ("in/a.mp4", "a") and sources[25] == ("in/b.avi", "b")
    assert sources[38] == ("in/eps.hdf5", "ep_0000") and sources[44] == ("in/eps.hdf5", "ep_0001")
    assert sources[48] == ("in/imgs", "imgs")
    first_video = [m for _, _, m in got if m["source"] == "in/a.mp4"]
    assert [m["frame"] for m in first_video] == list(range(25))
    assert first_video[3]["timestamp"] == pytest.approx(0.1)
    ep = [m for _, _, m in got if m["episode"] == "ep_0001"]
    assert ep[2]["timestamp"] == pytest.approx(0.2) and ep[2]["camera"] == "top"  # 10 Hz episodes
    shapes = {m["source"]: img.shape for _, img, m in got}
    # Short side resized to 24 px, aspect kept: 64x48 -> 32x24, 50x40 -> 30x24, 32x32 -> 24x24.
    assert shapes == {
        "in/a.mp4": (24, 32, 3),
        "in/b.avi": (24, 32, 3),
        "in/eps.hdf5": (24, 24, 3),
        "in/imgs": (24, 30, 3),
    }
    img = next(img for _, img, m in got if m["episode"] == "ep_0001")
    assert abs(int(img.mean()) - 40) <= 2  # the episode's RGB colour survived (no BGR swap)
    assert index["skipped"] == [] and index["config"] == {}
    assert sorted(os.listdir(tmp_path / "out" / ".r900ssl-shard" / "segments")) == []


def test_stride_resize_null_and_bottom_camera(inputs, tmp_path):
    index = shard(
        [inputs / "eps.hdf5", inputs / "a.mp4"], tmp_path / "out", stride=3, resize=None, camera="bottom"
    )
    got = samples(tmp_path / "out")
    assert index["total_frames"] == 9 + 2 + 2  # ceil(25/3) + ceil(6/3) + ceil(4/3)
    assert [m["frame"] for _, _, m in got if m["source"] == "a.mp4"] == list(range(0, 25, 3))
    assert {m["source"]: img.shape for _, img, m in got} == {"a.mp4": (48, 64, 3), "eps.hdf5": (16, 16, 3)}


def test_byte_identical_for_reruns_workers_and_parts(inputs, tmp_path):
    shard(inputs, tmp_path / "one")
    reference = shard_bytes(tmp_path / "one")
    shard(inputs, tmp_path / "two", workers=2)
    assert shard_bytes(tmp_path / "two") == reference
    part0 = shard(inputs, tmp_path / "parts", part="0/2")
    assert part0["part"] == 0 and not (tmp_path / "parts" / "index.json").exists()
    merged = shard(inputs, tmp_path / "parts", part="1/2")
    assert shard_bytes(tmp_path / "parts") == reference
    assert merged["shards"] == read_index(tmp_path / "one")["shards"]


def test_different_settings_on_same_output_are_refused(inputs, tmp_path):
    shard(inputs, tmp_path / "out")
    with pytest.raises(
        DataError, match="holds shards of a different input or config .*use a new output directory"
    ):
        shard(inputs, tmp_path / "out", jpeg_quality=50)


def test_modified_completed_shard_is_detected_not_rewritten(inputs, tmp_path):
    out = tmp_path / "out"
    shard(inputs, out)
    with open(out / "frames-000002.tar", "r+b") as f:
        f.seek(1000)
        f.write(b"x")
    with pytest.raises(DataError, match="frames-000002.tar' does not match its completion record"):
        shard(inputs, out)


KILL_SCRIPT = textwrap.dedent("""
    import sys, time
    import r900ssl.data.sharding as sh
    fast = sh.encode_jpeg_bgr
    def slow(*args, **kw):  # slow the run down so that the test can kill it mid-way
        time.sleep(0.03)
        return fast(*args, **kw)
    sh.encode_jpeg_bgr = slow
    sh.ShardingRun(sys.argv[1], sys.argv[2], sh.ShardSettings(frames_per_shard=10, resize=24),
                   progress=False).run()
""")


def stat_of(path):
    st = os.stat(path)
    return st.st_ino, st.st_mtime_ns, sha256_file(path)


@pytest.mark.parametrize("kill_when_shards", [1, 3])
def test_resume_after_kill_9(inputs, tmp_path, kill_when_shards):
    shard(inputs, tmp_path / "ref")
    reference = shard_bytes(tmp_path / "ref")
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-c", KILL_SCRIPT, str(inputs), str(out)])
    deadline = time.time() + 60
    while (
        len(list(out.glob("frames-*.tar"))) < kill_when_shards
        and proc.poll() is None
        and time.time() < deadline
    ):
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL, "the run finished before it could be killed"
    done = {p.name: stat_of(p) for p in out.glob("frames-*.tar")}
    assert kill_when_shards <= len(done) < len(reference)
    assert not (out / "index.json").exists()
    shard(inputs, out)
    assert shard_bytes(out) == reference  # no duplicate, no missing frame, same bytes
    assert {name: stat_of(out / name) for name in done} == done  # completed shards untouched
    assert [k for k, _, _ in samples(out)] == [k for k, _, _ in samples(tmp_path / "ref")]
    assert not list(out.glob(".*.partial")) and not os.listdir(out / ".r900ssl-shard" / "segments")


def truncated_avi(path, keep=0.6):
    make_video(path, 13, fourcc="MJPG")
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])
    return path


def test_corrupt_video_is_skipped_and_a_truncated_one_keeps_its_decoded_frames(inputs, tmp_path):
    (inputs / "garbage.mp4").write_bytes(b"\0not a video" * 100)
    truncated_avi(inputs / "cut.avi")
    index = shard(inputs, tmp_path / "out")
    assert index["skipped"] == [
        {"input": "in/garbage.mp4", "reason": "corrupt: neither PyAV nor OpenCV can open the video"}
    ]
    [cut] = index["truncated"]
    assert cut["input"] == "in/cut.avi" and cut["claimed"] == 13 and 0 < cut["decoded"] < 13
    assert index["total_frames"] == 55 + cut["decoded"]  # the good inputs are all there, and the cut's start
    kept = [m["frame"] for _, _, m in samples(tmp_path / "out") if m["source"] == "in/cut.avi"]
    assert kept == list(range(cut["decoded"]))


def test_strict_skips_a_cut_video_and_stops_at_other_bad_input(inputs, tmp_path, caplog):
    truncated_avi(inputs / "cut.avi")
    with caplog.at_level("WARNING", logger="r900ssl"):
        index = shard(inputs, tmp_path / "out", strict=True)
    [cut] = index["skipped"]
    assert cut["input"] == "in/cut.avi" and cut["claimed"] == 13 and 0 < cut["decoded"] < 13
    assert cut["reason"] == f"truncated: decoded {cut['decoded']} of 13 frames (strict=true)"
    assert index["truncated"] == []
    assert index["total_frames"] == 55  # every good input, nothing of the cut one
    assert "in/cut.avi" not in {m["source"] for _, _, m in samples(tmp_path / "out")}
    warned = [r.getMessage() for r in caplog.records if "cut.avi" in r.getMessage()]
    assert warned == [f"skipping in/cut.avi: {cut['reason']}"]
    # the same inputs without strict keep the cut video's frames: that output is not strict's to resume
    with pytest.raises(DataError, match="holds shards of a different input or config"):
        shard(inputs, tmp_path / "out")
    (inputs / "cut.avi").unlink()
    (inputs / "garbage.mp4").write_bytes(b"junk")
    with pytest.raises(
        DataError,
        match=r"input 'in/garbage.mp4': corrupt: neither PyAV nor OpenCV can open the video \(strict=true\)",
    ):
        shard(inputs, tmp_path / "out2", strict=True)


def test_strict_stops_at_an_undecodable_image(inputs, tmp_path):
    (inputs / "imgs" / "img_003.png").write_bytes(b"broken")
    with pytest.raises(
        DataError, match=r"^image 'imgs/img_003.png': corrupt: cannot decode the image \(strict=true\)$"
    ):
        shard(inputs / "imgs", tmp_path / "out", strict=True)


def test_strict_skips_a_cut_video_on_a_part_boundary_once(inputs, tmp_path):
    truncated_avi(inputs / "b.avi")  # slots 25..37: shards 2 and 3, one in each part of 0/2 (6 shards)
    shard(inputs, tmp_path / "parts", part="0/2", strict=True, workers=2)
    merged = shard(inputs, tmp_path / "parts", part="1/2", strict=True)
    [cut] = merged["skipped"]
    assert cut["input"] == "in/b.avi" and cut["claimed"] == 13
    assert merged["total_frames"] == 25 + 6 + 4 + 7
    whole = shard(inputs, tmp_path / "whole", strict=True)
    assert shard_bytes(tmp_path / "parts") == shard_bytes(tmp_path / "whole")
    assert merged["skipped"] == whole["skipped"]


def test_corrupt_image_is_skipped_alone(inputs, tmp_path):
    (inputs / "imgs" / "img_003.png").write_bytes(b"broken")
    index = shard(inputs / "imgs", tmp_path / "out")
    assert index["total_frames"] == 6
    assert index["skipped"] == [{"input": "imgs/img_003.png", "reason": "corrupt: cannot decode the image"}]


def test_bad_inputs_and_options(tmp_path, inputs):
    with pytest.raises(DataError, match="input '.*nowhere' does not exist"):
        shard(tmp_path / "nowhere", tmp_path / "out")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataError, match="input '.*empty' holds no videos, image folders or episode files"):
        shard(tmp_path / "empty", tmp_path / "out")
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(DataError, match="has an unsupported type '.txt'"):
        shard(tmp_path / "notes.txt", tmp_path / "out")
    with pytest.raises(DataError, match="input is empty"):
        shard([], tmp_path / "out")
    with pytest.raises(ConfigError, match="part='2/2', expected 'i/n' with 0 <= i < n"):
        shard(inputs, tmp_path / "out", part="2/2")
    with pytest.raises(ConfigError, match="stride=0, expected a positive integer"):
        ShardSettings(stride=0)
    with pytest.raises(ConfigError, match="resize=2, expected the short side in pixels"):
        ShardSettings(resize=2)
    with pytest.raises(ConfigError, match="unknown camera 'side'; choices: bottom, top"):
        make_plan(inputs, ShardSettings(camera="side"))


def test_cli_runs_and_reports_errors_in_one_line(inputs, tmp_path):
    cmd = [
        sys.executable,
        "-m",
        "r900ssl.shard",
        f"input={inputs / 'b.avi'}",
        f"output={tmp_path / 'out'}",
        "frames_per_shard=5",
        "progress=false",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    assert "13 frames in 3 shards, 0 inputs skipped" in proc.stdout
    index = json.loads((tmp_path / "out" / "index.json").read_text())
    assert index["config"]["frames_per_shard"] == 5 and index["config"]["resize"] == 256
    proc = subprocess.run(
        [*cmd[:3], "input=/does/not/exist", *cmd[4:]], capture_output=True, text=True, check=False
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1] == "error: input '/does/not/exist' does not exist"
    assert np.all([not line.startswith("Traceback") for line in proc.stderr.splitlines()])


@pytest.mark.parametrize(
    "hw, short, expect",
    [
        ((720, 1280), 256, (256, 455)),
        ((721, 1283), 256, (256, 456)),
        ((48, 64), 24, (24, 32)),
        ((40, 50), 64, (64, 80)),
        ((300, 200), 100, (150, 100)),
    ],
)
def test_resize_short_side_sizes_and_quality(hw, short, expect):
    from r900ssl.data.sources import resize_short_side

    rng = np.random.default_rng(0)
    img = cv2.resize(rng.integers(0, 256, (8, 8, 3), dtype=np.uint8), hw[::-1], interpolation=cv2.INTER_CUBIC)
    out = resize_short_side(img, short)
    assert out.shape == (*expect, 3)
    # The fast two-step shrink stays close to a direct box filter.
    ref = cv2.resize(img, expect[::-1], interpolation=cv2.INTER_AREA if short < min(hw) else cv2.INTER_LINEAR)
    assert np.abs(out.astype(int) - ref.astype(int)).mean() < 2.0


def test_parts_running_at_the_same_time(inputs, tmp_path):
    shard(inputs, tmp_path / "ref")
    script = (
        "import sys; from r900ssl.data.sharding import ShardingRun, ShardSettings\n"
        "ShardingRun(sys.argv[1], sys.argv[2], ShardSettings(frames_per_shard=10, resize=24), part=sys.argv[3],"
        " progress=False).run()\n"
    )
    procs = [
        subprocess.Popen([sys.executable, "-c", script, str(inputs), str(tmp_path / "out"), f"{i}/3"])
        for i in range(3)
    ]
    assert [p.wait() for p in procs] == [0, 0, 0]
    assert shard_bytes(tmp_path / "out") == shard_bytes(tmp_path / "ref")
    assert read_index(tmp_path / "out")["shards"] == read_index(tmp_path / "ref")["shards"]


FAULTS_CHILD = """
import resource, sys
import numpy as np
from r900ssl.data.shards import keep_frame_buffers
if not keep_frame_buffers():
    print("unsupported"); sys.exit()
def touch():  # a frame-sized buffer, written (faulted in), freed
    a = np.empty(720 * 1280 * 3, np.uint8); a[::4096] = 1
    b = np.empty(256 * 455 * 3, np.uint8); b[::4096] = 1
touch()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(50):
    touch()
print((resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 50)
"""


def test_frame_buffers_are_reused_not_faulted_in_again():
    """After keep_frame_buffers, freed frame-sized buffers (a 720p BGR frame, a 256-px one) are
    reused without new page faults (glibc's defaults give about 15 per pair here, and about 260 per
    frame in the sharder)."""
    out = subprocess.run([sys.executable, "-c", FAULTS_CHILD], capture_output=True, text=True, check=True)
    if out.stdout.strip() == "unsupported":
        pytest.skip("the C library has no mallopt")
    assert float(out.stdout) < 5
