"""Run another ``python -m r900ssl.<name>`` entry point as a child process of a study step.

Why a child process: each entry point is the tool a user runs by hand, with its own Hydra config,
thread settings and clean-up; the step's wall-clock is then exactly that tool's; and on a cluster the
same command line takes ``hydra/launcher=slurm``. The child dies with the study (``PR_SET_PDEATHSIG``)
so a killed study leaves no orphan training behind, and its output goes both to the console (progress
bars stay live) and to ``<step>/logs/<module>.log``; on failure the step's error quotes the child's
``error: ...`` line.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from r900ssl.study.graph import StepFailed

_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:  # runs in the child between fork and exec
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    except OSError:  # not Linux: the child may outlive a kill -9 of the study
        pass


def python_exe(configured: str | None = None) -> str:
    return configured or sys.executable


def run_module(
    module: str,
    overrides: Sequence[str],
    log_path: Path,
    *,
    python: str | None = None,
    env: dict[str, str] | None = None,
    echo: bool = True,
    step: str = "",
    nproc: int = 1,
) -> None:
    """Run ``python -m <module> <overrides...>``; raise :class:`StepFailed` quoting its error on failure.

    ``nproc > 1`` starts it under ``torchrun --nproc_per_node=nproc`` (DDP on one node).
    """
    log_path.parent.mkdir(parents=True, exist_ok=True)
    launch = ["-m", "torch.distributed.run", "--standalone", f"--nproc_per_node={nproc}"] if nproc > 1 else []
    cmd = [python_exe(python), *launch, "-m", module, *[str(o) for o in overrides]]
    child_env = {**os.environ, **(env or {})}
    child_env.setdefault("OMP_NUM_THREADS", "1")
    tail = bytearray()
    with open(log_path, "ab") as log:
        log.write(("$ " + " ".join(cmd) + "\n").encode())
        log.flush()
        proc = subprocess.Popen(
            cmd,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            env=child_env,
            # prctl only (async-signal-safe); there is no other stdlib way to tie the child's life to ours.
            preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None,  # noqa: PLW1509
        )
        assert proc.stdout is not None
        try:
            while (
                chunk := proc.stdout.read1(65536) if hasattr(proc.stdout, "read1") else proc.stdout.read(4096)
            ):
                log.write(chunk)
                log.flush()
                tail.extend(chunk)
                del tail[:-8192]
                if echo:
                    sys.stderr.buffer.write(chunk)
                    sys.stderr.flush()
            rc = proc.wait()
        except BaseException:
            proc.kill()
            proc.wait()
            raise
    if rc != 0:
        raise StepFailed(
            f"step {step or module!r}: python -m {module} exited with status {rc}: {_error_line(tail)} (log: {log_path})"
        )


def _error_line(tail: bytes) -> str:
    """The child's one-line ``error: ...`` if it printed one, else its last meaningful lines."""
    text = tail.decode(errors="replace").replace("\r", "\n")
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and "HYDRA_FULL_ERROR" not in ln]
    for ln in reversed(lines):
        if ln.startswith("error:"):
            return ln
    return " | ".join(lines[-3:]) if lines else "(no output)"
