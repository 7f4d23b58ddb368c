"""Run a whole study: build its step graph, run it resumably, publish the report at the top of the run
folder (``run_study(cfg)`` is what ``python -m r900ssl.study`` does; ``cfg`` is ``r900ssl/configs/study.yaml``
with ``+study=<name>``)."""

from __future__ import annotations

import dataclasses
import functools
import shlex
import shutil
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from r900ssl.cli import CONFIG_DIR
from r900ssl.errors import ConfigError
from r900ssl.resolvers import run_dir_of
from r900ssl.study import steps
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


def step_commands(plan) -> dict[str, list[str] | None]:
    """Each step's entry-point command lines, learnt by running its function with a runtime that records
    them instead of starting them, on a scratch output folder (a dry run writes nothing into the run
    folder); ``None`` for a step that reads an earlier step's output before its command."""
    import tempfile

    from r900ssl.study.graph import StepContext

    graph, out = plan.graph, {}
    with tempfile.TemporaryDirectory(prefix="r900ssl-dry-run-") as scratch:
        for name in graph.order():
            step = graph.steps[name]
            rt = getattr(step.fn, "keywords", {}).get("rt")
            record: list = []
            if rt is not None:
                dry = functools.partial(step.fn.func, rt=dataclasses.replace(rt, record=record, echo=False))
                ctx = StepContext(name=name, out=Path(scratch) / name, inputs={d: graph.step_dir(d) for d in step.deps},
                                  config=step.config, run_dir=graph.run_dir, resumed=False)  # fmt: skip
                try:
                    dry(ctx)
                except Exception:  # noqa: BLE001, S110 - after its commands a step reads what they wrote: none here
                    pass
            where = str(Path(scratch) / name)
            out[name] = [shlex.join(["python", "-m", module, *overrides]).replace(where, str(graph.step_dir(name)))
                         for module, overrides in record] or None  # fmt: skip
    return out


def dry_run_listing(cfg: DictConfig, plan, run_dir: Path) -> str:
    """What ``dry_run=true`` prints: a header with the run folder, then each step's state, fingerprint and
    command."""
    graph = plan.graph
    status, fps, commands = graph.status(), graph.fingerprints(), step_commands(plan)
    todo = sum(state != "done" for state in status.values())
    lines = [f"study {cfg.name}: {len(status)} steps, {todo} to run, {len(status) - todo} done",
             f"run_dir: {run_dir}", "", f"{'step':<40} {'state':<8} fingerprint"]  # fmt: skip
    for name, state in status.items():
        lines.append(f"{name:<40} {state:<8} {fps[name]}")
        step = graph.steps[name]
        if commands[name]:
            lines += [f"    $ {command}" for command in commands[name]]
        elif getattr(step.fn, "func", None) is steps.report:
            lines.append("    (runs in the study's own process: it writes report.md and report.html)")
        else:
            lines.append(f"    (reads what {', '.join(step.deps)} wrote: its command is known once they have run)")
    lines += [f"not run: {reason}" for reason in plan.not_run]
    return "\n".join(lines)


def run_study(cfg: DictConfig) -> Path | None:
    if cfg.get("name") in (None, "???"):
        raise ConfigError(f"choose a study with +study=<name>; choices: {', '.join(study_names())}")
    plan = build_plan(cfg)
    graph = plan.graph
    run_dir = run_dir_of(cfg)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
    if cfg.dry_run:
        print(dry_run_listing(cfg, plan, run_dir))
        return None
    graph.run(targets=list(cfg.only) or None, redo=list(cfg.redo))
    if graph.done_record("report") is None:
        return None
    report = publish(graph.step_dir("report"), run_dir)
    for line in graph.done_record("report")["result"].get("headline", []):
        print(line)
    print(f"report: {report} (and {report.with_suffix('.html')})")
    return report
