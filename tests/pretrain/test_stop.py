"""Stopping ``python -m r900ssl.pretrain`` from outside: Ctrl-C saves and exits 130, a signal while the
loader blocks exits 75 with the state saved, and the rerun resumes."""

import os
import signal
import subprocess
import sys
import time

import torch

CELL = ("+experiment=moco_vits", "trainer=cpu_smoke", "trainer.progress=false", "logger.wandb.mode=disabled")


def _start(*overrides: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "r900ssl.pretrain", *CELL, *overrides]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def _wait_for(cond, proc: subprocess.Popen, seconds: float = 240) -> None:
    deadline = time.monotonic() + seconds
    while not cond() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    assert proc.poll() is None, proc.communicate()[1]
    assert cond(), "timed out"


def _finish(proc: subprocess.Popen, timeout: float) -> tuple[str, str]:
    try:
        return proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()


def test_ctrl_c_saves_exits_130_without_a_traceback_and_the_rerun_resumes(tmp_path):
    args = ("trainer.max_steps=100000", "trainer.ckpt_every=100000", "trainer.log_every=1", f"run_dir={tmp_path}")
    proc = _start(*args)
    log = tmp_path / "metrics.jsonl"
    _wait_for(lambda: log.exists() and log.stat().st_size > 0, proc)
    proc.send_signal(signal.SIGINT)
    out, err = _finish(proc, 120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    saved = torch.load(tmp_path / "checkpoints/last.pt", weights_only=True)["step"]
    assert saved >= 1 and f"stopped at step {saved}; rerun to resume (SIGINT" in err
    assert f"step {saved}/100000 loss" in out + err  # the progress line of a run without a terminal
    rerun = subprocess.run(
        [sys.executable, "-m", "r900ssl.pretrain", *CELL, f"trainer.max_steps={saved + 1}", f"run_dir={tmp_path}"],
        capture_output=True, text=True, env=dict(os.environ, OMP_NUM_THREADS="1"), timeout=300, check=False,
    )
    assert rerun.returncode == 0, rerun.stderr
    assert f"resumed from step {saved}" in rerun.stdout + rerun.stderr


# The synthetic frame source, patched to block for ever from batch 2 on (a shard that never arrives).
BLOCKING_SOURCE = """
import runpy, time
import r900ssl.data.synthetic as synthetic
original = synthetic.SyntheticFrames.batch
def blocking(self, position):
    while position >= 2:
        time.sleep(0.05)
    return original(self, position)
synthetic.SyntheticFrames.batch = blocking
runpy.run_module("r900ssl.pretrain", run_name="__main__")
"""


def test_sigterm_while_the_loader_blocks_saves_and_exits_75(tmp_path):
    cmd = [sys.executable, "-c", BLOCKING_SOURCE, *CELL, "trainer.log_every=1", f"run_dir={tmp_path}"]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    log = tmp_path / "metrics.jsonl"
    _wait_for(lambda: log.exists() and len(log.read_text().splitlines()) >= 2, proc)
    time.sleep(0.5)  # now waiting for batch 2, which never comes
    proc.send_signal(signal.SIGTERM)
    _out, err = _finish(proc, 60)
    assert proc.returncode == 75, err
    assert "stopped at step 2; rerun to resume (SIGTERM" in err and "Traceback" not in err
    assert torch.load(tmp_path / "checkpoints/last.pt", weights_only=True)["step"] == 2
