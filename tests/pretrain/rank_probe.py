"""``torchrun ... tests/pretrain/rank_probe.py OVERRIDES``: ``python -m r900ssl.pretrain OVERRIDES`` with two
recorders, for the launcher tests.

* ``BatchAugment``'s first call on each rank also augments one fixed batch (the same pixels on every rank)
  with a copy of its random state and writes a checksum of the result to ``$PROBE_DIR/augment-rank<r>.txt``:
  equal inputs, so different checksums mean different augmentation parameters per rank.
* every ``torch.save`` to a path and every rename onto a ``*.pt`` file appends the file's name to ``$PROBE_DIR/saves-rank<r>.txt``.
"""

import os
import runpy
from pathlib import Path

import torch

from r900ssl.data.views import BatchAugment

PROBE = Path(os.environ["PROBE_DIR"])
RANK = int(os.environ.get("RANK", "0"))
_call, _save, _replace = BatchAugment.__call__, torch.save, os.replace


def probed_call(self, views, *args, **kwargs):
    if not getattr(self, "_probed", False):
        self._probed = True
        state = self.generator.get_state()
        first = views["views"][0] if isinstance(views, dict) else views[0]
        fixed = torch.arange(first.numel(), dtype=torch.int64).remainder(251).to(torch.uint8)
        out = _call(self, [fixed.view_as(first).to(first.device)])
        self.generator.set_state(state)
        (PROBE / f"augment-rank{RANK}.txt").write_text(f"{float(out[0].double().sum()):.6f}\n")
    return _call(self, views, *args, **kwargs)


def probed_save(obj, f, *args, **kwargs):
    if isinstance(f, (str, os.PathLike)):  # files only (not the in-memory buffers of collectives)
        _record(f)
    return _save(obj, f, *args, **kwargs)


def _record(path) -> None:
    with open(PROBE / f"saves-rank{RANK}.txt", "a") as log:
        log.write(f"{Path(path).name}\n")


def probed_replace(src, dst, *args, **kwargs):
    # r900ssl.io's atomic writer saves into an open temporary file, then renames it onto the target
    if str(dst).endswith(".pt"):
        _record(dst)
    return _replace(src, dst, *args, **kwargs)


BatchAugment.__call__ = probed_call
os.replace = probed_replace
torch.save = probed_save
runpy.run_module("r900ssl.pretrain", run_name="__main__", alter_sys=True)
