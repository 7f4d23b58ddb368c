"""``bench/gpu_check.py --dry-run``: every part of the GPU check runs end to end on the CPU (tiny encoders,
one step, gloo) and the JSON report has each figure."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_gpu_check_dry_run_writes_every_figure(tmp_path):
    out = tmp_path / "gpu_check.json"
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT))
    proc = subprocess.run(
        [sys.executable, str(ROOT / "bench/gpu_check.py"), "--dry-run", "--out", str(out)],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=600,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    report = json.loads(out.read_text())
    assert report["dry_run"] is True and {"name", "driver", "torch"} <= set(report["device"])
    cells = {(r["objective"], r["encoder"]) for r in report["train"]}
    assert cells == {
        ("moco_v3", "vit_tiny"),
        ("dino", "vit_tiny"),
        ("mae", "vit_tiny"),
        ("moco_v3", "resnet_tiny"),
    }
    for row in report["train"]:
        assert row["images_per_s"] > 0 and row["gflops_per_image"] > 0 and row["precision"] == "bf16", row
    assert all(
        math.isfinite(report[k]["samples_per_s"]) and report[k]["samples_per_s"] > 0
        for k in ("augment", "loader")
    )
    assert report["ddp"] == {**report["ddp"], "backend": "gloo", "ok": True}
    assert "wrote" in proc.stdout
