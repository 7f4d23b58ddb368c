"""What the tests that start ``python -m r900ssl.pretrain`` in a child process share."""

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
# The smallest pre-training run on a CPU: the smoke trainer on 32 synthetic frames, no bar, no wandb.
SMOKE = (
    "trainer=cpu_smoke",
    "frames.synthetic_frames=32",
    "trainer.progress=false",
    "logger.wandb.mode=disabled",
)


def child_env(**extra) -> dict[str, str]:
    """This process's environment for a child run: one thread, wandb off, the checkout importable."""
    env = dict(os.environ, OMP_NUM_THREADS="1", WANDB_MODE="disabled", **extra)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env
