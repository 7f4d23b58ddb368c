"""Every experiment cell composes to the values recorded in ``cell_configs.json`` (default and cpu_smoke).

The snapshot was written from the hand-written cells before they were reduced to recipe + differences. The
config is composed as the entry point composes it (``compose`` then ``effective_config``, what ``run`` uses)
and compared value for value on every key the code reads (``run_dir`` and ``export`` relative to the
working directory). Not compared, because they only fed the hand-made
smoke merge or the values above and the code never reads them: ``smoke``, ``smoke_overrides``, ``encoder.smoke``
(the stand-in is now chosen by r900ssl/configs/smoke/) and ``recipe`` (read by the trainer config; its composed values are
compared under ``trainer``; the node gained ``warmup_epochs``).
"""

import json
import os
from pathlib import Path

import pytest

from r900ssl.cli import CONFIG_DIR

SNAPSHOT = json.loads((Path(__file__).parent / "cell_configs.json").read_text())
COMPARED = ("encoder", "objective", "trainer", "frames", "views", "seed", "device", "run_dir", "export", "knn",
            "logger", "name")  # fmt: skip
CELLS = sorted(p.stem for p in (Path(CONFIG_DIR) / "experiment").glob("*.yaml"))


def test_the_snapshot_covers_every_cell_both_ways():
    assert sorted(SNAPSHOT) == sorted(f"{c}/{t}" for c in CELLS for t in ("default", "cpu_smoke"))
    assert len(CELLS) == 12


@pytest.mark.parametrize("trainer", ["default", "cpu_smoke"])
@pytest.mark.parametrize("cell", CELLS)
def test_cell_composes_to_the_recorded_values(compose_pretrain_as_run, cell, trainer):
    cfg = compose_pretrain_as_run(f"+experiment={cell}", f"trainer={trainer}")
    want = SNAPSHOT[f"{cell}/{trainer}"]
    want["encoder"].pop("smoke", None)
    got = {k: cfg[k] for k in COMPARED}
    # run_dir is Hydra's output directory, which Hydra makes absolute: the recorded relative default
    # (runs/pretrain/<name>-<trainer>) is the same folder, so existing runs resume there.
    got["run_dir"], got["export"] = os.path.relpath(got["run_dir"]), os.path.relpath(got["export"])
    for key in COMPARED:
        assert got[key] == want[key], key
