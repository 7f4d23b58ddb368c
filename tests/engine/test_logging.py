import json

import pytest

from r900ssl.engine.logging import RunLogger, WandbConfig
from r900ssl.errors import ConfigError


def test_csv_and_jsonl_rows_new_columns_and_resume_truncation(tmp_path):
    log = RunLogger(tmp_path)
    log.log(1, {"loss": 1.0})
    log.log(2, {"loss": 0.5, "lr": 0.1})  # a new column rewrites the CSV header
    log.log(3, {"loss": float("nan")})
    header, *rows = (tmp_path / "metrics.csv").read_text().splitlines()
    assert header == "step,loss,lr" and rows == ["1,1.0,", "2,0.5,0.1", "3,nan,"]
    again = RunLogger(tmp_path)  # a resumed run whose checkpoint was at step 2
    again.resume_from(2)
    assert [json.loads(r)["step"] for r in (tmp_path / "metrics.jsonl").read_text().splitlines()] == [1, 2]
    assert (tmp_path / "metrics.csv").read_text().splitlines()[1:] == ["1,1.0,", "2,0.5,0.1"]


def test_wandb_offline_run_writes_local_files(tmp_path):
    log = RunLogger(tmp_path, config={"x": 1}, wandb=WandbConfig(mode="offline", project="r900ssl-test"))
    log.start_wandb()
    log.log(1, {"loss": 1.0})
    log.close()
    assert list((tmp_path / "wandb").glob("offline-run-*"))
    assert (tmp_path / "wandb_id.txt").read_text().strip()
    with pytest.raises(ConfigError, match="unknown wandb mode 'cloud'; choices: offline, online, disabled"):
        WandbConfig(mode="cloud")
