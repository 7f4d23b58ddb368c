"""Fixtures of the data tests (helpers in tests/_helpers/datatools.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests._helpers.datatools import make_episode_file, make_image_folder, make_video


@pytest.fixture
def inputs(tmp_path) -> Path:
    """in/a.mp4 (25 frames), in/b.avi (13), in/imgs/ (7 images), in/eps.hdf5 (6 + 4 frames): 55 frames."""
    root = tmp_path / "in"
    root.mkdir()
    make_video(root / "a.mp4", 25)
    make_video(root / "b.avi", 13, fourcc="MJPG")
    make_image_folder(root / "imgs", 7)
    make_episode_file(root / "eps.hdf5")
    return root
