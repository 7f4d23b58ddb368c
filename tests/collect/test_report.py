"""Reports: Tab. I/II/VI numbers from episode files, Markdown + PNG figures, collection.json for the study."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from r900ssl.collect import balance
from r900ssl.collect.report import gather, report_run, write_report
from r900ssl.collect.stages import dataset_record, resolve_parts
from r900ssl.collect.store import StageStore
from r900ssl.io import atomic_write_json
from tests._helpers.stage_files import fake_stage_episode


def _run(tmp_path):
    rng = np.random.default_rng(0)
    for k in range(10):  # S1: 4 of 10 succeed, 55 s each
        fake_stage_episode(tmp_path, "S1", k, rng.uniform(-0.05, 0.05, 2), success=k % 3 == 0)
    for k in range(5):
        fake_stage_episode(tmp_path, "S3_12", k, rng.uniform(-0.05, 0.05, 2), success=k < 2)
    train = resolve_parts(tmp_path, "S3_12", [{"from": "S1"}])
    atomic_write_json(
        StageStore(tmp_path, "S3_12").root / "train_set.json", dataset_record(train, "estimated")
    )
    return train


def test_numbers_follow_the_episode_files(tmp_path):
    train = _run(tmp_path)
    st = gather(tmp_path)["stages"]
    assert (st["S1"]["successes"], st["S1"]["episodes"]) == (4, 10)
    assert st["S1"]["hours_per_100"] == pytest.approx(10 * 55.0 / 4 * 100 / 3600)
    assert st["S1"]["label_agreement"] == [10, 10]
    lo, hi = st["S1"]["wilson"]
    assert lo < 0.4 < hi
    l1 = balance.l1_avg([e["green_start_est"] for e in train])
    assert st["S3_12"]["train_l1_avg"] == pytest.approx(l1) and st["S3_12"]["train_count"] == 4


def test_report_writes_markdown_figures_and_collection_json(tmp_path):
    _run(tmp_path)
    assert report_run(tmp_path) == tmp_path / "report" / "collect.md"
    md = (tmp_path / "report" / "collect.md").read_text()
    assert "| S1 | 4 / 10 | 0.400" in md and "| S3_12 | 2 / 5 |" in md
    assert "| Human (paper's 3.8 h) | 3.8 | 0.23 | 0.00 | 95.00 | 95.23 |" in md
    for png in ("fig5_S1.png", "fig5_S3_12.png", "fig6_composition.png"):
        assert (tmp_path / "report" / png).stat().st_size > 1000
    coll = json.loads((tmp_path / "collection.json").read_text())
    assert coll["table_ii"]["S1"] == [4, 10]
    assert coll["table_vi"]["pi3_12"]["success"] == [2, 5]


def test_cli_writes_the_report_and_prints_its_path(tmp_path):
    _run(tmp_path)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "r900ssl.collect_report", f"run_dir={tmp_path}", "figures=false"]
    run = subprocess.run(cmd, check=False, capture_output=True, text=True, env=env, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip().endswith(str(tmp_path / "report" / "collect.md"))
    assert not (tmp_path / "report" / "fig5_S1.png").exists()
    bad = subprocess.run(
        [*cmd[:3], f"run_dir={tmp_path / 'nothing'}"],
        check=False,
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
    )
    assert bad.returncode == 2 and bad.stderr.strip().splitlines()[-1].startswith("error: ")
    assert "is not a collection run folder" in bad.stderr


def test_report_errors_are_one_line(tmp_path):
    from r900ssl.errors import R900Error

    with pytest.raises(R900Error, match="is not a collection run folder"):
        write_report(tmp_path / "nothing")
