"""Atomic writes, the weights-only loader and the JSON plainifier of :mod:`r900ssl.io`."""

from __future__ import annotations

import dataclasses
import json
import os
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from r900ssl.errors import DataError
from r900ssl.io import (
    TMP_MARK,
    atomic_open,
    atomic_torch_save,
    atomic_write_json,
    atomic_write_text,
    safe_torch_load,
    temp_sibling,
    to_plain,
)


def _leftovers(folder: Path) -> list[str]:
    return [p.name for p in folder.iterdir() if TMP_MARK in p.name]


def test_exception_mid_write_keeps_the_old_file_and_no_temp(tmp_path):
    path = tmp_path / "x.txt"
    atomic_write_text(path, "old")
    with pytest.raises(RuntimeError), atomic_open(path, "w") as f:
        f.write("half of the new")
        raise RuntimeError("killed")
    assert path.read_text() == "old"
    assert _leftovers(tmp_path) == []


def test_unserialisable_json_keeps_the_old_file(tmp_path):
    path = tmp_path / "x.json"
    atomic_write_json(path, {"a": 1})
    with pytest.raises(DataError, match="x.json"):
        atomic_write_json(path, {"a": object()})
    with pytest.raises(DataError):
        atomic_write_json(path, {"a": float("nan")}, allow_nan=False)
    assert json.loads(path.read_text()) == {"a": 1}
    assert _leftovers(tmp_path) == []


def test_torch_save_failure_keeps_the_old_file(tmp_path):
    path = tmp_path / "ckpt.pt"
    atomic_torch_save({"w": torch.ones(2)}, path)
    with pytest.raises(Exception):  # noqa: B017 - pickling a lambda fails with whatever torch raises
        atomic_torch_save({"f": lambda: 0}, path)
    assert torch.equal(safe_torch_load(path)["w"], torch.ones(2))
    assert _leftovers(tmp_path) == []


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_permissions_follow_the_umask(tmp_path, umask):
    old = os.umask(umask)
    try:
        atomic_write_text(tmp_path / "a.txt", "x")
        atomic_torch_save({"a": 1}, tmp_path / "b.pt")
    finally:
        os.umask(old)
    for name in ("a.txt", "b.pt"):
        assert (tmp_path / name).stat().st_mode & 0o777 == 0o666 & ~umask


def test_creates_the_folder_and_tmp_names_are_siblings(tmp_path):
    path = tmp_path / "deep" / "er" / "a.json"
    atomic_write_json(path, [1, 2], indent=None)
    assert path.read_text() == "[1, 2]\n"
    a, b = temp_sibling(path), temp_sibling(path)
    assert a.parent == path.parent and a != b and TMP_MARK in a.name


@dataclasses.dataclass
class _Point:
    x: float
    where: Path


def test_to_plain_cases():
    cfg = OmegaConf.create({"a": {"b": [1, 2]}, "c": "${a.b}"})
    assert to_plain(cfg) == {"a": {"b": [1, 2]}, "c": [1, 2]}
    assert to_plain({1: np.int64(3), "f": np.float32(0.5), "t": (True, np.bool_(False))}) == {
        "1": 3,
        "f": 0.5,
        "t": [True, False],
    }
    assert type(to_plain(np.int64(3))) is int and type(to_plain(np.bool_(True))) is bool
    assert to_plain(np.arange(4).reshape(2, 2)) == [[0, 1], [2, 3]]
    assert to_plain(torch.tensor(2.5)) == 2.5
    assert to_plain(torch.ones(2, requires_grad=True)) == [1.0, 1.0]
    assert to_plain(Path("/a/b")) == "/a/b"
    assert to_plain(_Point(1.0, Path("p"))) == {"x": 1.0, "where": "p"}
    assert to_plain({3, 1, 2}) == [1, 2, 3]
    assert to_plain(float("inf")) == float("inf")
    assert to_plain([float("nan"), 1.0], finite=True) == [None, 1.0]
    assert to_plain(object, fallback=lambda v: "X") == "X"
    json.dumps(to_plain({"k": [np.float64(1), Path("x"), {"n": np.zeros(2)}]}), allow_nan=False)


class _Evil:
    def __reduce__(self):
        return (os.system, ("echo pwned",))


def test_safe_torch_load_rejects_code_execution(tmp_path):
    path = tmp_path / "evil.pt"
    torch.save({"x": _Evil()}, path)
    with pytest.raises(DataError) as err:
        safe_torch_load(path)
    assert "\n" not in str(err.value) and "evil.pt" in str(err.value)


def test_safe_torch_load_truncated_and_missing_files(tmp_path):
    path = tmp_path / "t.pt"
    torch.save({"w": torch.randn(64, 64)}, path)
    path.write_bytes(path.read_bytes()[:500])
    with pytest.raises(DataError) as err:
        safe_torch_load(path)
    assert "\n" not in str(err.value) and "t.pt" in str(err.value)
    with pytest.raises(DataError, match="does not exist"):
        safe_torch_load(tmp_path / "none.pt")
    path.write_bytes(pickle.dumps([1, 2], protocol=2)[:-3])
    with pytest.raises(DataError):
        safe_torch_load(path)


def test_safe_torch_load_map_location_and_extra_globals(tmp_path):
    import argparse

    path = tmp_path / "a.pt"
    torch.save({"args": argparse.Namespace(lr=0.1), "w": torch.ones(1)}, path)
    with pytest.raises(DataError):
        safe_torch_load(path)
    state = safe_torch_load(path, map_location="cpu", safe_globals=[argparse.Namespace])
    assert state["args"].lr == 0.1 and state["w"].device.type == "cpu"
