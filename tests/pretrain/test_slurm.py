"""Sweeps, timeouts and preemptions on a real one-node SLURM cluster on this machine
(``scripts/slurm_local.sh`` installs and starts munged, slurmctld and slurmd when needed).

``python -m r900ssl.pretrain -m ... hydra/launcher=slurm_cpu`` submits through hydra-submitit-launcher:
a sweep is one job array; submitit's SIGUSR2 before the time limit and SLURM's SIGTERM on a requeue make
the trainer save, the job is requeued, and the next attempt resumes from ``run_dir/checkpoints/last.pt``.
"""

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests._helpers.pretrain_cli import ROOT, SMOKE, child_env

# CPU-sized launcher settings for the 2-core test machine: one core per job
LAUNCHER = ("hydra/launcher=slurm_cpu", "hydra.launcher.cpus_per_task=1", "hydra.launcher.mem_gb=1")
RESUMED = re.compile(r"resumed from step (\d+)")


@pytest.fixture(scope="module")
def slurm():
    """The local cluster's environment; stopped afterwards only if this fixture started it."""
    folder = Path(os.environ.get("R900_SLURM_DIR", "/tmp/r900ssl-slurm"))
    if (
        os.geteuid() != 0
        and subprocess.run(["which", "slurmctld"], check=False, capture_output=True).returncode != 0
    ):
        pytest.skip("SLURM is not installed and apt-get needs root")
    start = subprocess.run(
        ["bash", str(ROOT / "scripts/slurm_local.sh"), "start", str(folder)],
        check=False,
        capture_output=True,
        text=True,
    )
    assert start.returncode == 0, start.stderr[-2000:]
    started = "already running" not in start.stderr
    env = child_env(SLURM_CONF=str(folder / "slurm.conf"))
    env["PATH"] = env.get("PATH", "") + ":/usr/sbin"
    yield env
    if started:
        subprocess.run(
            ["bash", str(ROOT / "scripts/slurm_local.sh"), "stop", str(folder)],
            check=False,
            capture_output=True,
        )


def _sweep(env, sweep, *overrides, wait=True):
    cmd = [sys.executable, "-m", "r900ssl.pretrain", "-m", *overrides, *SMOKE, *LAUNCHER]
    cmd += [f"hydra.sweep.dir={sweep}", f"run_dir={sweep}/runs/${{name}}"]
    if wait:
        return subprocess.run(
            cmd, check=False, capture_output=True, text=True, env=env, cwd=ROOT, timeout=600
        )
    return subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, cwd=ROOT, start_new_session=True
    )


def _rows(run_dir):
    path = Path(run_dir) / "metrics.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def _job_id(sweep):
    """The SLURM id of the one job of a one-cell sweep: submitit's folder for it exists from submission on."""
    folder = Path(sweep) / ".submitit"
    ids = (
        sorted(p.name for p in folder.iterdir() if re.fullmatch(r"\d+(_\d+)?", p.name))
        if folder.exists()
        else []
    )
    return ids[0] if ids else None


def _log_text(sweep):
    return "".join(p.read_text(errors="replace") for p in Path(sweep).glob(".submitit/*/*_log.*"))


def _wait(predicate, seconds, what, sweep):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(1)
    raise AssertionError(f"no {what} within {seconds} s; job logs:\n{_log_text(sweep)[-3000:]}")


def _resumed_at(sweep):
    steps = [int(m) for m in RESUMED.findall(_log_text(sweep))]
    return max(steps) if steps else None


def _stop(proc, env, job):
    if job:
        subprocess.run(["scancel", job], env=env, check=False, capture_output=True)
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=60)


@pytest.mark.slow
def test_two_cell_sweep_runs_as_one_job_array_and_writes_both_encoders(slurm, tmp_path):
    proc = _sweep(slurm, tmp_path, "+experiment=moco_vits,dino_vits", "trainer.max_steps=3")
    assert proc.returncode == 0, proc.stderr[-3000:]
    for cell in ("moco_vits", "dino_vits"):
        meta = json.loads((tmp_path / "runs" / cell / "encoder.pt.json").read_text())["meta"]
        assert meta["experiment"] == cell and meta["steps"] == 3
    # one array job, tasks 0 and 1 (folders <array id>_<task>)
    tasks = sorted(p.name for p in (tmp_path / ".submitit").iterdir() if re.fullmatch(r"\d+_\d+", p.name))
    assert len(tasks) == 2 and len({t.split("_")[0] for t in tasks}) == 1, tasks
    assert {t.split("_")[1] for t in tasks} == {"0", "1"}


# Two long runs (far more steps than they get through): one with a 3-minute limit for the timeout test,
# one for the preemption test; both start when the first of those tests needs them and run side by side.
LONG = (
    "+experiment=moco_vits",
    "trainer.max_steps=100000",
    "trainer.log_every=1",
    "trainer.ckpt_every=100000",
)
# submitit asks SLURM for SIGUSR2 60 s before the limit. slurmctld checks limits every 30 s, so the signal
# comes 120-150 s into the job and always at least one check before the limit itself. A 2-minute limit
# (signal at 60-90 s) failed once with the suite's longest test on the other core: the log held no
# "Caught signal SIGUSR2" though the job had been requeued.
TIMEOUT = ("hydra.launcher.timeout_min=3", "hydra.launcher.signal_delay_s=60")


@pytest.fixture(scope="module")
def long_runs(slurm, tmp_path_factory):
    folders = {"timeout": tmp_path_factory.mktemp("timeout"), "preempt": tmp_path_factory.mktemp("preempt")}
    procs = {
        "timeout": _sweep(slurm, folders["timeout"], *LONG, *TIMEOUT, wait=False),
        "preempt": _sweep(slurm, folders["preempt"], *LONG, "hydra.launcher.timeout_min=10", wait=False),
    }
    jobs = {}
    try:
        for name, folder in folders.items():
            jobs[name] = _wait(lambda f=folder: _job_id(f), 90, "job", folder)
        yield folders, jobs
    finally:
        for name, proc in procs.items():
            _stop(proc, slurm, jobs.get(name) or _job_id(folders[name]))


@pytest.mark.slow
def test_scontrol_requeue_preempts_and_the_job_resumes_from_its_checkpoint(slurm, long_runs):
    folders, jobs = long_runs
    sweep = folders["preempt"]
    run_dir = sweep / "runs" / "moco_vits"
    _wait(lambda: len(_rows(run_dir)) >= 3, 180, "three steps", sweep)
    requeue = subprocess.run(
        ["scontrol", "requeue", jobs["preempt"]], env=slurm, check=False, capture_output=True, text=True
    )
    assert requeue.returncode == 0, requeue.stderr
    resumed = _wait(lambda: _resumed_at(sweep), 180, "resumed attempt", sweep)
    _wait(lambda: len(_rows(run_dir)) >= resumed + 2, 120, "steps after the resume", sweep)
    text = _log_text(sweep)
    # SLURM's SIGTERM: the trainer saved after its step and exited 75; the requeued job resumed there
    assert f"stopped at step {resumed}; rerun to resume (SIGTERM" in text and resumed >= 3
    steps = [r["step"] for r in _rows(run_dir)]
    assert steps == list(range(1, len(steps) + 1))
    # Stopped here, not at the module's end: the job would train on beside the timeout test's own.
    subprocess.run(["scancel", jobs["preempt"]], env=slurm, check=False, capture_output=True)


@pytest.mark.slow
@pytest.mark.timeout(900)  # the 3-minute limit, the requeue and the uninterrupted rerun: 3.5-4.5 minutes inside make test
def test_timeout_sends_sigusr2_requeues_and_the_resumed_curve_continues_the_uninterrupted_one(
    slurm, long_runs, compose_pretrain, monkeypatch, tmp_path
):
    folders, jobs = long_runs
    sweep = folders["timeout"]
    run_dir = sweep / "runs" / "moco_vits"
    resumed = _wait(lambda: _resumed_at(sweep), 420, "resumed attempt", sweep)
    _wait(lambda: len(_rows(run_dir)) >= resumed + 2, 120, "steps after the resume", sweep)
    subprocess.run(["scancel", jobs["timeout"]], env=slurm, check=False, capture_output=True)
    text = _log_text(sweep)
    # The trainer finished its step and saved (the only checkpoints come from the signal:
    # ckpt_every=100000), then called submitit's handler, which requeued the job as timed out.
    assert "Caught signal SIGUSR2" in text and "this job is timed-out" in text and "Requeued job" in text
    rows = _rows(run_dir)
    steps = [r["step"] for r in rows]
    assert steps == list(range(1, len(rows) + 1)) and resumed > 0

    # The same run without interruption (in this process, stopped after the same number of steps).
    from r900ssl import pretrain
    from r900ssl.data import synthetic

    original = synthetic.SyntheticFrames.batch
    last = len(rows)

    def stop_after(self, position):
        # SIGTERM while the batch after step `last` is drawn: a signal during a data wait stops at once,
        # with the state of the last finished step
        if position == last:
            os.kill(os.getpid(), signal.SIGTERM)
        return original(self, position)

    monkeypatch.setattr(synthetic.SyntheticFrames, "batch", stop_after)
    with pytest.raises(SystemExit):
        pretrain.run(compose_pretrain(*LONG, *SMOKE, f"run_dir={tmp_path / 'ref'}"))
    reference = _rows(tmp_path / "ref")
    assert [r["step"] for r in reference] == steps
    assert [r["loss"] for r in rows] == [r["loss"] for r in reference]
