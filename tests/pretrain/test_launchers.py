"""The launch paths of ``python -m r900ssl.pretrain`` beyond one process: ``torchrun`` with two processes
on gloo, and a Hydra multirun through the submitit launcher's local executor (the SLURM code path minus
the scheduler)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from tests._helpers.pretrain_cli import ROOT, SMOKE
from tests._helpers.pretrain_cli import child_env as _env


def _rows(run_dir):
    return [json.loads(line) for line in (Path(run_dir) / "metrics.jsonl").read_text().splitlines()]


def _torchrun(*args, env):
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2", *args]
    proc = subprocess.run(cmd, check=False, capture_output=True, text=True, env=env, cwd=ROOT, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


@pytest.mark.slow
def test_torchrun_two_processes_train_checkpoint_on_rank0_resume_and_augment_per_rank(tmp_path):
    run_dir, probe = tmp_path / "run", tmp_path / "probe"
    probe.mkdir()
    common = (
        "+experiment=moco_vits",
        *SMOKE,
        f"run_dir={run_dir}",
        "trainer.log_every=2",
        "trainer.ckpt_every=4",
        "views.photometric=batch",  # the batch augmentation (on the CPU `auto` would pick the per-image path)
    )
    env = _env()
    _torchrun("-m", "r900ssl.pretrain", *common, "trainer.max_steps=4", env=env)
    state = torch.load(run_dir / "checkpoints/last.pt", weights_only=True)
    assert state["step"] == 4 and state["world_size"] == 2 and len(state["rng"]) == 2
    assert sorted(p.name for p in (run_dir / "checkpoints").iterdir()) == ["last.pt"]
    assert [r["step"] for r in _rows(run_dir)] == [2, 4]

    # The rerun with a longer schedule resumes at step 4 (the probe also records saves and augmentation).
    proc = _torchrun(
        str(ROOT / "tests/pretrain/rank_probe.py"),
        *common,
        "trainer.max_steps=8",
        env=_env(PROBE_DIR=str(probe)),
    )
    assert "resumed from step 4" in proc.stdout + proc.stderr
    assert [r["step"] for r in _rows(run_dir)] == [2, 4, 6, 8]
    assert torch.load(run_dir / "checkpoints/last.pt", weights_only=True)["step"] == 8
    # one checkpoint (at step 8), written by rank 0 only (through a temporary file, then renamed)
    saves = (probe / "saves-rank0.txt").read_text().split()
    assert len([s for s in saves if s.startswith("last.pt")]) == 1, saves
    assert not (probe / "saves-rank1.txt").exists()
    # the same pixels get different photometric parameters on the two ranks
    augments = [(probe / f"augment-rank{r}.txt").read_text() for r in (0, 1)]
    assert augments[0] != augments[1], augments
    meta = json.loads((run_dir / "encoder.pt.json").read_text())["meta"]
    assert meta["steps"] == 8


@pytest.mark.slow
def test_multirun_through_the_submitit_local_executor_runs_each_cell_as_its_own_job(tmp_path):
    sweep = tmp_path / "sweep"
    cmd = [
        sys.executable,
        "-m",
        "r900ssl.pretrain",
        "-m",
        "+experiment=moco_vits,mae_vits",
        *SMOKE,
        "trainer.max_steps=2",
        "trainer.log_every=1",
        "hydra/launcher=submitit_local",
        "hydra.launcher.timeout_min=10",
        f"hydra.sweep.dir={sweep}",
        f"run_dir={tmp_path}/runs/${{name}}",
    ]
    proc = subprocess.run(cmd, check=False, capture_output=True, text=True, env=_env(), cwd=ROOT, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    for cell in ("moco_vits", "mae_vits"):
        run_dir = tmp_path / "runs" / cell
        assert [r["step"] for r in _rows(run_dir)] == [1, 2]
        assert json.loads((run_dir / "encoder.pt.json").read_text())["meta"]["experiment"] == cell
    # two jobs: the local executor names each job's folder by the id of the process that ran it
    jobs = sorted(p for p in (sweep / ".submitit").iterdir() if p.is_dir() and p.name.isdigit())
    assert len(jobs) == 2 and os.getpid() not in {int(p.name) for p in jobs}, [p.name for p in jobs]
    assert all(len(list(job.glob("*_result.pkl"))) == 1 for job in jobs)
