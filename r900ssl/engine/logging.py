"""Run logging: ``metrics.csv`` and ``metrics.jsonl`` in the run directory, optionally Weights & Biases.

wandb runs ``offline`` by default (files under ``run_dir/wandb``, sync later with ``wandb sync``); set
``logger.wandb.mode=online`` to stream, ``disabled`` to skip it. Only the main rank writes anything.
On resume, rows logged after the checkpoint's step are dropped so the files show one clean curve.
"""

from __future__ import annotations

import csv
import json
import math
import os
import secrets
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from r900ssl.engine import dist
from r900ssl.errors import ConfigError
from r900ssl.io import atomic_open, atomic_write_text

WANDB_MODES = ("offline", "online", "disabled")


@dataclass
class WandbConfig:
    mode: str = "offline"  # offline | online | disabled
    project: str = "r900ssl"  # wandb project
    entity: str | None = None  # wandb team / user; None = your default
    name: str | None = None  # run name shown in the UI; None = the run directory's name
    tags: list[str] = field(default_factory=list)  # free-form tags

    def __post_init__(self):
        if self.mode not in WANDB_MODES:
            raise ConfigError(f"unknown wandb mode {self.mode!r}; choices: {', '.join(WANDB_MODES)}")


class RunLogger:
    """Write one row of scalar metrics per ``log(step, metrics)`` call to CSV, JSONL and wandb."""

    def __init__(
        self,
        run_dir: str | os.PathLike,
        *,
        config: Mapping[str, Any] | None = None,
        wandb: WandbConfig | Mapping[str, Any] | None = None,
    ):
        self.run_dir = Path(run_dir)
        self.csv_path = self.run_dir / "metrics.csv"
        self.jsonl_path = self.run_dir / "metrics.jsonl"
        self.config = dict(config or {})
        if isinstance(wandb, Mapping):
            wandb = WandbConfig(**wandb)
        self.wandb_cfg = wandb
        self._wandb_run = None
        self._columns: list[str] = []
        self.rows: list[dict[str, Any]] = []
        self._opened = False

    @property
    def enabled(self) -> bool:
        # Asked at use, not at construction: the logger may be built before torch.distributed is set up.
        return dist.is_main()

    def _open(self) -> None:
        if self._opened or not self.enabled:
            return
        self._opened = True
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.rows = self._read_rows()
        for row in self.rows:
            self._extend_columns(row)

    def _read_rows(self) -> list[dict[str, Any]]:
        if not self.jsonl_path.exists():
            return []
        rows = []
        for line in self.jsonl_path.read_text().splitlines():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                break  # a line cut off by a crash ends the usable log
        return rows

    def _extend_columns(self, row: Mapping[str, Any]) -> bool:
        new = [k for k in row if k not in self._columns]
        self._columns.extend(new)
        return bool(new)

    def resume_from(self, step: int) -> None:
        """Forget rows after ``step`` (they were logged by a run that died before its next checkpoint)."""
        if not self.enabled:
            return
        self._open()
        kept = [r for r in self.rows if r.get("step", 0) <= step]
        if len(kept) != len(self.rows) or not self.csv_path.exists():
            self.rows = kept
            self._rewrite()

    def start_wandb(self) -> None:
        if not self.enabled or self.wandb_cfg is None or self.wandb_cfg.mode == "disabled" or self._wandb_run:
            return
        import wandb

        self._open()
        id_file = self.run_dir / "wandb_id.txt"
        run_id = id_file.read_text().strip() if id_file.exists() else secrets.token_hex(4)
        atomic_write_text(id_file, run_id + "\n")
        cfg = self.wandb_cfg
        self._wandb_run = wandb.init(
            project=cfg.project,
            entity=cfg.entity,
            name=cfg.name or self.run_dir.name,
            tags=list(cfg.tags),
            mode=cfg.mode,
            dir=str(self.run_dir),
            config=self.config,
            id=run_id,
            resume="allow",
        )

    def log(self, step: int, metrics: Mapping[str, float]) -> None:
        if not self.enabled:
            return
        self._open()
        row = {"step": int(step), **{k: _scalar(v) for k, v in metrics.items()}}
        self.rows.append(row)
        with self.jsonl_path.open("a") as f:
            f.write(json.dumps(row) + "\n")
        if self._extend_columns(row) or not self.csv_path.exists():
            self._rewrite_csv()
        else:
            with self.csv_path.open("a", newline="") as f:
                csv.DictWriter(f, fieldnames=self._columns).writerow(row)
        if self._wandb_run is not None:
            self._wandb_run.log(dict(row), step=int(step))

    def _rewrite(self) -> None:
        atomic_write_text(self.jsonl_path, "".join(json.dumps(r) + "\n" for r in self.rows))
        self._rewrite_csv()

    def _rewrite_csv(self) -> None:
        with atomic_open(self.csv_path, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=self._columns or ["step"])
            writer.writeheader()
            writer.writerows(self.rows)

    def close(self) -> None:
        if self._wandb_run is not None:
            self._wandb_run.finish()
            self._wandb_run = None


def _scalar(value: Any) -> float | int | str | None:
    if hasattr(value, "item"):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)  # JSON has no nan/inf
    return value
