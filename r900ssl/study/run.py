"""Run a whole study: build its step graph, run it resumably, publish the report at the top of the run
folder (``run_study(cfg)`` is what ``python -m r900ssl.study`` does; ``cfg`` is ``r900ssl/configs/study.yaml``
with ``+study=<name>``)."""

from __future__ import annotations

import shutil
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from r900ssl.cli import CONFIG_DIR
from r900ssl.errors import ConfigError
from r900ssl.resolvers import run_dir_of
from r900ssl.study.plan import build_plan


def study_names() -> list[str]:
    return sorted(p.stem for p in (Path(CONFIG_DIR) / "study").glob("*.yaml"))


def publish(report_dir: Path, run_dir: Path) -> Path:
    """Copy the report step's files to the top of the run folder, where users look for them."""
    for name in ("report.md", "report.html"):
        shutil.copyfile(report_dir / name, run_dir / name)
    shutil.rmtree(run_dir / "figures", ignore_errors=True)  # figures of an earlier report must not linger
    if (report_dir / "figures").exists():
        shutil.copytree(report_dir / "figures", run_dir / "figures")
    return run_dir / "report.md"


def run_study(cfg: DictConfig) -> Path | None:
    if cfg.get("name") in (None, "???"):
        raise ConfigError(f"choose a study with +study=<name>; choices: {', '.join(study_names())}")
    plan = build_plan(cfg)
    graph = plan.graph
    run_dir = run_dir_of(cfg)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
    if cfg.dry_run:
        fps = graph.fingerprints()
        for name, state in graph.status().items():
            print(f"{name:<40} {state:<8} {fps[name]}")
        for reason in plan.not_run:
            print(f"not run: {reason}")
        return None
    graph.run(targets=list(cfg.only) or None, redo=list(cfg.redo))
    if graph.done_record("report") is None:
        return None
    report = publish(graph.step_dir("report"), run_dir)
    for line in graph.done_record("report")["result"].get("headline", []):
        print(line)
    print(f"report: {report} (and {report.with_suffix('.html')})")
    return report
