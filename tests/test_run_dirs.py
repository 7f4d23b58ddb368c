"""An entry point's run folder is Hydra's output directory: ``run_dir=X`` and ``hydra.run.dir=X`` each put
every output in X, the default folder is the same one a rerun resumes from, and ``-m`` gives each job a
folder under the sweep dir. Runs the real ``python -m`` entry points in a scratch working directory."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf

PRETRAIN = ("+experiment=moco_r18", "trainer=cpu_smoke", "frames.synthetic_frames=32", "trainer.log_every=1",
            "logger.wandb.mode=disabled", "trainer.progress=false")  # fmt: skip
PRETRAIN_OUTPUTS = ("encoder.pt", "encoder.pt.json", "checkpoints/last.pt", "metrics.jsonl", "config.yaml",
                    ".hydra/config.yaml", ".hydra/overrides.yaml")  # fmt: skip
POLICY_OUTPUTS = ("policy.pt", "train_summary.json", "checkpoints/last.pt", "config.yaml", ".hydra/config.yaml")


def _run(cwd: Path, module: str, *overrides: str) -> str:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "WANDB_MODE": "disabled"}
    out = subprocess.run([sys.executable, "-m", module, *overrides], cwd=cwd, env=env, capture_output=True,
                         text=True, timeout=600, check=False)  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stderr + out.stdout


def _steps(run_dir: Path) -> list[int]:
    return [json.loads(line)["step"] for line in (run_dir / "metrics.jsonl").read_text().splitlines()]


def _assert_all_in(run_dir: Path, outputs: tuple[str, ...], cwd: Path) -> None:
    assert [p for p in outputs if not (run_dir / p).is_file()] == [], sorted(map(str, run_dir.rglob("*")))
    assert not (cwd / "runs").exists() and not (cwd / "outputs").exists()  # nothing in the default places


@pytest.mark.parametrize("override", ["run_dir", "hydra.run.dir"])
def test_pretrain_run_dir_or_hydra_run_dir_holds_every_output(tmp_path, override):
    _run(tmp_path, "r900ssl.pretrain", *PRETRAIN, "trainer.max_steps=1", f"{override}=there")
    _assert_all_in(tmp_path / "there", PRETRAIN_OUTPUTS, tmp_path)
    recorded = json.loads((tmp_path / "there" / "encoder.pt.json").read_text())["meta"]["run_dir"]
    assert (tmp_path / recorded).resolve() == (tmp_path / "there").resolve()


def test_pretrain_default_folder_is_kept_and_a_rerun_resumes_there(tmp_path):
    _run(tmp_path, "r900ssl.pretrain", *PRETRAIN, "trainer.max_steps=1")
    run_dir = tmp_path / "runs" / "pretrain" / "moco_r18-cpu_smoke"  # the name every existing run has
    assert (run_dir / ".hydra" / "config.yaml").is_file() and _steps(run_dir) == [1]
    _run(tmp_path, "r900ssl.pretrain", *PRETRAIN, "trainer.max_steps=2")
    assert _steps(run_dir) == [1, 2]  # resumed at step 1, not started again
    assert sorted(p.name for p in (tmp_path / "runs" / "pretrain").iterdir()) == ["moco_r18-cpu_smoke"]


def test_pretrain_sweep_gives_each_job_a_folder_under_the_sweep_dir(tmp_path):
    _run(tmp_path, "r900ssl.pretrain", "-m", *PRETRAIN, "trainer.max_steps=1", "seed=0,1", "hydra.sweep.dir=sweep")
    jobs = sorted(p.name for p in (tmp_path / "sweep").iterdir() if p.is_dir())
    assert jobs == ["0_moco_r18-cpu_smoke", "1_moco_r18-cpu_smoke"]
    for job in jobs:
        assert (tmp_path / "sweep" / job / "encoder.pt").is_file() and _steps(tmp_path / "sweep" / job) == [1]
    seeds = [OmegaConf.load(tmp_path / "sweep" / j / "config.yaml").seed for j in jobs]
    assert seeds == [0, 1]  # job i ran the i-th override
    recorded = [OmegaConf.load(tmp_path / "sweep" / j / ".hydra" / "overrides.yaml")[-1] for j in jobs]
    assert recorded == ["seed=0", "seed=1"]  # each job's own .hydra/ record, written by the job
    assert (tmp_path / "sweep" / "multirun.yaml").is_file()
    assert not (tmp_path / "runs").exists()


def _demos(path: Path) -> Path:
    from r900ssl.data.episodes import Episode, EpisodeWriter

    g = np.random.default_rng(0)
    with EpisodeWriter(path) as w:
        for e in range(2):
            w.write(Episode(name=f"ep{e}", top_rgb=g.integers(0, 256, (8, 32, 32, 3), dtype=np.uint8),
                            proprio=g.random((8, 5), dtype=np.float32), actions=g.random((8, 5), dtype=np.float32),
                            attrs={"success": True, "task": "stack_two_layer", "subtask": "full", "stage": "demo",
                                   "seed": e, "green_start": [0.0, 0.0, 0.005], "red_start": [0.03, 0.0, 0.005]}))  # fmt: skip
    return path


@pytest.mark.parametrize("override", ["run_dir", "hydra.run.dir"])
def test_train_policy_run_dir_or_hydra_run_dir_holds_every_output(tmp_path, override):
    demos = _demos(tmp_path / "demos.hdf5")
    _run(tmp_path, "r900ssl.train_policy", "policy=bc_gmm_tiny", f"data.episodes={demos}", "trainer.max_steps=2",
         "trainer.progress=false", "device=cpu", "features.cache_dir=cache", f"{override}=there")  # fmt: skip
    _assert_all_in(tmp_path / "there", POLICY_OUTPUTS, tmp_path)
    summary = json.loads((tmp_path / "there" / "train_summary.json").read_text())
    assert (tmp_path / summary["policy_path"]).resolve() == (tmp_path / "there" / "policy.pt").resolve()
