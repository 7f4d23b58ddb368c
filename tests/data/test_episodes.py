import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import h5py
import numpy as np
import pytest

from r900ssl.data.episodes import EpisodeReader, EpisodeWriter, validate_episode
from r900ssl.errors import ConfigError, DataError
from tests._helpers.datatools import make_episode

REPO = Path(__file__).resolve().parents[2]  # the directory that holds the tests package


def test_round_trip_several_episodes_and_random_frame_access(tmp_path):
    path = tmp_path / "eps.hdf5"
    eps = [make_episode(f"ep_{i:04d}", n=3 + i, rng=np.random.default_rng(i)) for i in range(3)]
    eps[1].attrs["meta"] = {"policy": "pi_4", "notes": [1, 2]}
    eps[2].bottom_rgb = None
    with EpisodeWriter(path) as w:
        for ep in eps:
            w.write(ep)
    r = EpisodeReader(path)
    assert r.names() == ["ep_0000", "ep_0001", "ep_0002"] and len(r) == 3
    for ep in eps:
        got = r.load(ep.name)
        for f in ("top_rgb", "proprio", "actions", "flags"):
            np.testing.assert_array_equal(getattr(got, f), getattr(ep, f))
        assert len(got) == len(ep) == r.num_frames(ep.name)
        np.testing.assert_array_equal(r.frame(ep.name, 2, camera="top"), ep.top_rgb[2])
        np.testing.assert_array_equal(r.frame(ep.name, -1), ep.top_rgb[-1])
    np.testing.assert_array_equal(r.frame("ep_0001", 1, camera="bottom"), eps[1].bottom_rgb[1])
    assert r.load("ep_0002").bottom_rgb is None
    attrs = r.attrs("ep_0001")
    assert attrs["success"] is True and attrs["task"] == "stack_two_layer" and attrs["seed"] == 7
    assert attrs["green_start"] == pytest.approx((0.01, -0.02, 0.005))
    assert attrs["meta"] == {"policy": "pi_4", "notes": [1, 2]} and attrs["num_samples"] == 4
    with h5py.File(path) as f:  # robomimic layout
        assert f["data/ep_0001/obs/top_rgb"].chunks == (1, 12, 16, 3)
        assert f["data"].attrs["total"] == 3 + 4 + 5


def test_lazy_getitem_and_field_selection(tmp_path):
    path = tmp_path / "eps.hdf5"
    ep = make_episode(n=6)
    with EpisodeWriter(path) as w:
        w.write(ep)
    r = EpisodeReader(path)
    lazy = r["ep_0000"]
    assert isinstance(lazy.top_rgb, h5py.Dataset)
    np.testing.assert_array_equal(lazy.top_rgb[4], ep.top_rgb[4])
    part = r.load("ep_0000", fields=["actions"])
    assert part.top_rgb is None and part.actions.shape == (6, 5)
    with pytest.raises(ConfigError, match="unknown episode field 'rgb'; choices: actions"):
        r.load("ep_0000", fields=["rgb"])


def test_reader_over_directory_and_list(tmp_path):
    for k in range(2):
        with EpisodeWriter(tmp_path / f"part{k}.hdf5") as w:
            w.write(make_episode(f"ep_{k}", n=2))
    (tmp_path / "notes.txt").write_text("ignored")
    assert EpisodeReader(tmp_path).names() == ["ep_0", "ep_1"]
    assert EpisodeReader([tmp_path / "part1.hdf5"]).names() == ["ep_1"]


def test_duplicate_names_across_files_are_refused(tmp_path):
    for k in range(2):
        with EpisodeWriter(tmp_path / f"part{k}.hdf5") as w:
            w.write(make_episode("ep_same", n=2))
    with pytest.raises(DataError, match="episode 'ep_same' is in both .*part0.hdf5.*part1.hdf5"):
        EpisodeReader(tmp_path)


def test_append_adds_to_existing_file(tmp_path):
    path = tmp_path / "eps.hdf5"
    with EpisodeWriter(path) as w:
        w.write(make_episode("a", n=2))
    with EpisodeWriter(path, append=True) as w:
        w.write(make_episode("b", n=3))
        with pytest.raises(DataError, match="episode 'a': already in"):
            w.write(make_episode("a", n=2))
    assert EpisodeReader(path).names() == ["a", "b"]


def test_exception_leaves_no_file_and_keeps_the_old_one(tmp_path):
    path = tmp_path / "eps.hdf5"
    with pytest.raises(RuntimeError), EpisodeWriter(path) as w:
        w.write(make_episode("a"))
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []
    with EpisodeWriter(path) as w:
        w.write(make_episode("a"))
    before = path.read_bytes()
    with pytest.raises(RuntimeError), EpisodeWriter(path, append=True) as w:
        w.write(make_episode("b"))
        raise RuntimeError("boom")
    assert path.read_bytes() == before and sorted(os.listdir(tmp_path)) == ["eps.hdf5"]


def test_killed_writer_never_leaves_a_file_under_the_final_name(tmp_path):
    path = tmp_path / "eps.hdf5"
    code = textwrap.dedent(f"""
        import os, signal, sys
        sys.path.insert(0, {str(REPO)!r})
        from tests._helpers.datatools import make_episode
        from r900ssl.data.episodes import EpisodeWriter
        with EpisodeWriter({str(path)!r}) as w:
            w.write(make_episode("a", n=3))
            os.kill(os.getpid(), signal.SIGKILL)
    """)
    proc = subprocess.run([sys.executable, "-c", code], check=False)
    assert proc.returncode == -signal.SIGKILL
    assert not path.exists()
    leftovers = os.listdir(tmp_path)
    assert len(leftovers) == 1 and leftovers[0].startswith("eps.hdf5.tmp-")
    with pytest.raises(DataError, match="holds no"):  # the temp file is not taken for an episode file
        EpisodeReader(tmp_path)


@pytest.mark.parametrize(
    "change, message",
    [
        (
            lambda ep: setattr(ep, "actions", ep.actions[:, :4]),
            r"episode 'ep_0000': actions has shape \(5, 4\), expected \(5, 5\)",
        ),
        (
            lambda ep: setattr(ep, "proprio", ep.proprio.astype(np.float64)),
            "episode 'ep_0000': proprio has dtype float64, expected float32",
        ),
        (
            lambda ep: setattr(ep, "top_rgb", ep.top_rgb[..., :1]),
            r"episode 'ep_0000': top_rgb has shape \(5, 12, 16, 1\), expected \(n, H, W, 3\)",
        ),
        (
            lambda ep: setattr(ep, "top_rgb", ep.top_rgb.astype(np.float32)),
            "episode 'ep_0000': top_rgb has dtype float32, expected uint8",
        ),
        (
            lambda ep: setattr(ep, "actions", ep.actions[:3]),
            r"episode 'ep_0000': actions has shape \(3, 5\), expected \(5, 5\)",
        ),
        (
            lambda ep: setattr(ep, "actions", None),
            r"episode 'ep_0000': actions is missing, expected \(n, 5\)",
        ),
        (lambda ep: ep.attrs.pop("success"), "episode 'ep_0000': missing attribute\\(s\\) success"),
        (
            lambda ep: ep.attrs.update(task="stacking"),
            "episode 'ep_0000': attribute task is 'stacking'; choices: stack_two_layer, stack_extended, push",
        ),
        (
            lambda ep: ep.attrs.update(green_start=(0.0, 0.0)),
            r"episode 'ep_0000': attribute green_start has shape \(2,\), expected 3 numbers",
        ),
    ],
)
def test_wrong_shapes_dtypes_and_labels_name_episode_and_field(tmp_path, change, message):
    ep = make_episode()
    change(ep)
    with pytest.raises(DataError, match=message):
        validate_episode(ep)
    with pytest.raises(DataError, match=message), EpisodeWriter(tmp_path / "x.hdf5") as w:
        w.write(ep)
    assert os.listdir(tmp_path) == []


def test_push_episode_needs_no_cube_starts(tmp_path):
    ep = make_episode(task="push", subtask="full", stage="random")
    del ep.attrs["green_start"], ep.attrs["red_start"]
    assert validate_episode(ep) == 5


def test_reader_checks_a_file_written_by_other_tools(tmp_path):
    path = tmp_path / "foreign.hdf5"
    with h5py.File(path, "w") as f:
        g = f.create_group("data/demo_0")
        g["obs/top_rgb"] = np.zeros((4, 8, 8, 3), np.uint8)
        g["obs/proprio"] = np.zeros((4, 5), np.float32)
        g["actions"] = np.zeros((4, 7), np.float32)
    with pytest.raises(DataError, match=r"episode 'demo_0': actions has shape \(4, 7\), expected \(4, 5\)"):
        EpisodeReader(path)


def test_bad_paths_and_frame_errors(tmp_path):
    with pytest.raises(DataError, match="episode path '.*missing.hdf5' does not exist"):
        EpisodeReader(tmp_path / "missing.hdf5")
    (tmp_path / "junk.hdf5").write_bytes(b"not hdf5")
    with pytest.raises(DataError, match="junk.hdf5' cannot be read as HDF5"):
        EpisodeReader(tmp_path / "junk.hdf5")
    path = tmp_path / "eps.hdf5"
    with EpisodeWriter(path) as w:
        w.write(make_episode(bottom=False))
    r = EpisodeReader(path)
    with pytest.raises(DataError, match=r"frame 5 out of range, expected 0 <= i < 5"):
        r.frame("ep_0000", 5)
    with pytest.raises(ConfigError, match="unknown camera 'side'; choices: bottom, top"):
        r.frame("ep_0000", 0, camera="side")
    with pytest.raises(DataError, match="bottom_rgb is not stored"):
        r.frame("ep_0000", 0, camera="bottom")
    with pytest.raises(DataError, match="episode 'nope' not found"):
        r.attrs("nope")
