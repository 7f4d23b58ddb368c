"""Run a collection: the configured stage(s) in order into one run folder, then its report.

``run_collection(cfg)`` is what ``python -m r900ssl.collect`` does; ``cfg`` is ``r900ssl/configs/collect.yaml``
with either ``+stage=<name>`` (one stage) or ``sequence`` (every named stage, in order).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from r900ssl.cli import CONFIG_DIR, record_hydra_files
from r900ssl.errors import ConfigError

log = logging.getLogger("r900ssl.collect")
STAGE_DIR = Path(CONFIG_DIR) / "stage"


def stage_names() -> list[str]:
    return sorted(p.stem for p in STAGE_DIR.glob("*.yaml"))


def stage_configs(cfg: DictConfig) -> list[DictConfig]:
    """The stage(s) to run: ``+stage=<name>``, or every name of ``sequence`` (r900ssl/configs/stage/<name>.yaml)."""
    if "stage" in cfg and cfg.stage is not None:
        return [cfg.stage]
    out = []
    base = OmegaConf.create(OmegaConf.to_container(cfg, resolve=False))
    for name in cfg.sequence:
        path = STAGE_DIR / f"{name}.yaml"
        if not path.exists():
            raise ConfigError(f"unknown stage {name!r} in sequence; choices: {', '.join(stage_names())}")
        merged = OmegaConf.merge(base, {"stage": OmegaConf.load(path)})
        out.append(merged.stage)
    return out


def run_collection(cfg: DictConfig, **runner_kwargs) -> dict[str, Any]:
    """Run the configured stage(s) in ``cfg.run_dir``, then the report; -> state of every stage."""
    from r900ssl.collect.stages import RunState, StageRunner, StageSpec
    from r900ssl.errors import unknown_choice
    from r900ssl.spec import CAMERAS

    camera = (cfg.get("policy") or {}).get("camera", "top")
    if camera not in CAMERAS:  # checked before S1: a policy stage would only fail after hours of collection
        raise unknown_choice("policy.camera", camera, CAMERAS)
    run_dir = Path(cfg.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg))
    record_hydra_files()
    for stage_cfg in stage_configs(cfg):
        values = OmegaConf.to_container(stage_cfg, resolve=True)
        values["seed_base"] = int(cfg.seed) * 10_000_000 + int(values["seed_base"])
        spec = StageSpec.from_config(values)
        log.info("stage %s: %s", spec.name, "running")
        StageRunner(spec, cfg, run_dir, **runner_kwargs).run()
    if cfg.get("report", True):
        from r900ssl.collect.report import write_report

        write_report(run_dir, cfg)
    return RunState(run_dir).data["stages"]
