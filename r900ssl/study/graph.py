"""A small resumable step graph: the engine under ``python -m r900ssl.study``.

A study is a chain of expensive steps (generate frames, shard them, pre-train, train policies,
evaluate, report). Each :class:`Step` names its dependencies, the outputs it promises and the part of
the config it depends on. Its *fingerprint* hashes that config together with its dependencies'
fingerprints, so a change anywhere upstream redoes the step and everything downstream of it.

On disk, under ``<run_dir>/steps/``:

- ``<name>/`` : the finished step's outputs plus ``done.json`` (fingerprint, wall-clock, result);
- ``.<name>.partial/`` : a step in progress, with ``partial.json`` (its fingerprint). The step
  writes here; only when it returns and every declared output exists is the folder renamed to
  ``<name>/`` (``os.replace``, atomic on one file system). A step killed with ``kill -9`` leaves only
  the partial folder; the rerun hands that same folder back to the step when its fingerprint still
  matches, so a step with its own resume (trainer checkpoints, shard writer) continues where it
  stopped, and a step without one simply overwrites its files.

Every start, finish, skip and failure is appended to ``<run_dir>/events.jsonl``, which is also the
measured clock the report's cost columns use.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import resource
import shutil
import socket
import sys
import time
import traceback
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from r900ssl.errors import ConfigError, R900Error
from r900ssl.io import to_plain

DONE_FILE = "done.json"
PARTIAL_FILE = "partial.json"
EVENTS_FILE = "events.jsonl"


class StepFailed(R900Error):
    """A step raised or did not write what it promised; the message names the step."""


def fingerprint(payload: Any) -> str:
    """SHA-256 (first 16 hex digits) of ``payload`` as canonical JSON (sorted keys, no spaces).

    Non-JSON values (paths, tuples) are turned into strings/lists first so that equal configs give
    equal fingerprints whatever Python type they came in as.
    """
    text = json.dumps(to_plain(payload, fallback=repr), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass
class StepContext:
    """What a step function gets: where to write, where its inputs are, and its config."""

    name: str
    out: Path  # the (partial) folder this step writes into; renamed when the step returns
    inputs: dict[str, Path]  # dependency name -> its finished folder
    config: dict[str, Any]
    run_dir: Path
    resumed: bool = False  # True when ``out`` already held files from an interrupted attempt

    def input(self, name: str) -> Path:
        try:
            return self.inputs[name]
        except KeyError:
            raise ConfigError(
                f"step {self.name!r} asked for input {name!r}; it depends on: {', '.join(self.inputs)}"
            ) from None

    def result(self, name: str) -> dict[str, Any]:
        """The ``result`` dict a finished dependency returned."""
        return json.loads((self.input(name) / DONE_FILE).read_text())["result"]


@dataclass
class Step:
    """One named unit of work.

    ``fn(ctx) -> dict | None`` writes its files under ``ctx.out`` and may return a small JSON-able dict
    (metrics, relative paths) that is kept in ``done.json`` for the dependants and the report.
    ``outputs`` are paths relative to the step folder that must exist when ``fn`` returns.
    ``devices`` is how many accelerators (or CPU cores) the step occupies, for the cost columns.
    """

    name: str
    fn: Callable[[StepContext], dict[str, Any] | None]
    deps: tuple[str, ...] = ()
    config: dict[str, Any] = field(default_factory=dict)
    outputs: tuple[str, ...] = ()
    version: int = 1  # bump when the step's code changes what it writes
    devices: int = 1
    device_kind: str = "cpu"


class StepGraph:
    """Steps in a run folder, run in dependency order, skipping those already done with the same fingerprint."""

    def __init__(self, run_dir: str | Path, steps: Iterable[Step] = (), *, stream=None):
        self.run_dir = Path(run_dir)
        self.steps: dict[str, Step] = {}
        self.stream = stream if stream is not None else sys.stdout
        for step in steps:
            self.add(step)

    # ---- building -------------------------------------------------------------------------------
    def add(self, step: Step) -> Step:
        if step.name in self.steps:
            raise ConfigError(f"step {step.name!r} is defined twice")
        if not step.name or step.name.startswith(".") or "/" in step.name:
            raise ConfigError(f"step name {step.name!r} must be a plain folder name")
        self.steps[step.name] = step
        return step

    def order(self) -> list[str]:
        """Topological order (stable: insertion order among ready steps); unknown deps and cycles fail."""
        for step in self.steps.values():
            for dep in step.deps:
                if dep not in self.steps:
                    raise ConfigError(
                        f"step {step.name!r} depends on unknown step {dep!r}; steps: {', '.join(self.steps)}"
                    )
        done: list[str] = []
        state: dict[str, int] = {}

        def visit(name: str, chain: tuple[str, ...]) -> None:
            if state.get(name) == 2:
                return
            if state.get(name) == 1:
                raise ConfigError(f"step graph has a cycle: {' -> '.join(chain + (name,))}")
            state[name] = 1
            for dep in self.steps[name].deps:
                visit(dep, chain + (name,))
            state[name] = 2
            done.append(name)

        for name in self.steps:
            visit(name, ())
        return done

    def fingerprints(self) -> dict[str, str]:
        fps: dict[str, str] = {}
        for name in self.order():
            step = self.steps[name]
            fps[name] = fingerprint(
                {
                    "step": name,
                    "version": step.version,
                    "config": step.config,
                    "deps": {d: fps[d] for d in step.deps},
                }
            )
        return fps

    # ---- state on disk --------------------------------------------------------------------------
    def step_dir(self, name: str) -> Path:
        return self.run_dir / "steps" / name

    def partial_dir(self, name: str) -> Path:
        return self.run_dir / "steps" / f".{name}.partial"

    def done_record(self, name: str) -> dict[str, Any] | None:
        path = self.step_dir(name) / DONE_FILE
        try:
            return json.loads(path.read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            return None

    def status(self) -> dict[str, str]:
        """``done`` / ``stale`` (done with another fingerprint) / ``partial`` / ``todo`` per step."""
        fps = self.fingerprints()
        out = {}
        for name in self.order():
            rec = self.done_record(name)
            if rec is not None and rec.get("fingerprint") == fps[name]:
                out[name] = "done"
            elif self.partial_dir(name).exists():
                out[name] = "partial"
            elif rec is not None:
                out[name] = "stale"
            else:
                out[name] = "todo"
        return out

    def events(self) -> list[dict[str, Any]]:
        path = self.run_dir / EVENTS_FILE
        if not path.exists():
            return []
        rows = []
        for line in path.read_text().splitlines():
            with contextlib.suppress(json.JSONDecodeError):  # a line cut by kill -9
                rows.append(json.loads(line))
        return rows

    def _event(self, **row: Any) -> None:
        row = {"time": time.time(), **row}
        with open(self.run_dir / EVENTS_FILE, "a") as f:
            f.write(json.dumps(row) + "\n")
            f.flush()
            os.fsync(f.fileno())

    def _say(self, text: str) -> None:
        print(text, file=self.stream, flush=True)

    # ---- running --------------------------------------------------------------------------------
    def run(self, targets: Iterable[str] | None = None, *, redo: Iterable[str] = ()) -> dict[str, dict]:
        """Run ``targets`` (default: every step) and what they need; return each step's done record.

        ``redo`` names steps to rerun even when done (their dependants follow, since their inputs change).
        """
        order = self.order()
        wanted = set(order) if targets is None else self._closure(targets)
        redo = set(redo)
        for name in redo:
            if name not in self.steps:
                raise ConfigError(f"cannot redo unknown step {name!r}; steps: {', '.join(order)}")
        fps = self.fingerprints()
        (self.run_dir / "steps").mkdir(parents=True, exist_ok=True)
        records: dict[str, dict] = {}
        rerun: set[str] = set()
        todo = [n for n in order if n in wanted]
        with self._lock():
            t_all = time.monotonic()
            for i, name in enumerate(todo, 1):
                step = self.steps[name]
                tag = f"[{i}/{len(todo)}] {name}"
                rec = self.done_record(name)
                forced = name in redo or any(d in rerun for d in step.deps)
                if rec is not None and rec.get("fingerprint") == fps[name] and not forced:
                    records[name] = rec
                    self._event(event="skip", step=name, fingerprint=fps[name])
                    self._say(f"{tag:<44} skip (done {_fmt_s(rec.get('elapsed_s', 0.0))} earlier)")
                    continue
                rerun.add(name)
                records[name] = self._run_step(step, fps, tag)
            self._say(f"study steps finished in {_fmt_s(time.monotonic() - t_all)} ({self.run_dir})")
        return records

    def _closure(self, targets: Iterable[str]) -> set[str]:
        need: set[str] = set()
        stack = list(targets)
        while stack:
            name = stack.pop()
            if name not in self.steps:
                raise ConfigError(f"unknown step {name!r}; steps: {', '.join(self.steps)}")
            if name not in need:
                need.add(name)
                stack.extend(self.steps[name].deps)
        return need

    def _run_step(self, step: Step, fps: dict[str, str], tag: str) -> dict[str, Any]:
        fp = fps[step.name]
        final, partial = self.step_dir(step.name), self.partial_dir(step.name)
        resumed = False
        if partial.exists():
            try:
                resumed = json.loads((partial / PARTIAL_FILE).read_text()).get("fingerprint") == fp
            except (FileNotFoundError, json.JSONDecodeError):
                resumed = False
            if not resumed:  # an interrupted attempt with another config: its files mean nothing now
                shutil.rmtree(partial)
        partial.mkdir(parents=True, exist_ok=True)
        (partial / PARTIAL_FILE).write_text(json.dumps({"fingerprint": fp, "pid": os.getpid()}))
        ctx = StepContext(
            name=step.name,
            out=partial,
            inputs={d: self.step_dir(d) for d in step.deps},
            config=step.config,
            run_dir=self.run_dir,
            resumed=resumed,
        )
        self._event(event="start", step=step.name, fingerprint=fp, resumed=resumed)
        self._say(f"{tag:<44} running{' (resuming)' if resumed else ''} ...")
        t0, started, cpu0 = time.monotonic(), time.time(), _cpu_seconds()
        try:
            result = step.fn(ctx) or {}
            missing = [o for o in step.outputs if not (partial / o).exists()]
            if missing:
                raise StepFailed(
                    f"step {step.name!r} did not write its declared outputs: {', '.join(missing)}"
                )
        except BaseException as err:
            elapsed = time.monotonic() - t0
            self._event(
                event="fail", step=step.name, fingerprint=fp, elapsed_s=elapsed, error=repr(err)[:500]
            )
            self._say(f"{tag:<44} FAILED after {_fmt_s(elapsed)}: {err}")
            if isinstance(err, (R900Error, KeyboardInterrupt, SystemExit)):
                raise
            (self.run_dir / f"{step.name}.traceback.txt").write_text(traceback.format_exc())
            raise StepFailed(
                f"step {step.name!r} failed: {type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}"
                f" (traceback in {self.run_dir / (step.name + '.traceback.txt')})"
            ) from err
        elapsed = time.monotonic() - t0
        record = {
            "step": step.name,
            "fingerprint": fp,
            "config": step.config,
            "deps": {d: fps[d] for d in step.deps},
            "started": started,
            "finished": time.time(),
            "elapsed_s": elapsed,
            "cpu_s": _cpu_seconds() - cpu0,  # user + system of this process and its finished children
            "devices": step.devices,
            "device_kind": step.device_kind,
            "host": socket.gethostname(),
            "resumed": resumed,
            "result": to_plain(result, fallback=repr),
        }
        (partial / PARTIAL_FILE).unlink(missing_ok=True)
        (partial / DONE_FILE).write_text(json.dumps(record, indent=2))
        if final.exists():  # a stale earlier result: move it aside first so the swap is one rename
            stale = final.with_name(f".{step.name}.stale-{os.getpid()}")
            os.replace(final, stale)
            os.replace(partial, final)
            shutil.rmtree(stale, ignore_errors=True)
        else:
            os.replace(partial, final)
        self._event(event="done", step=step.name, fingerprint=fp, elapsed_s=elapsed)
        self._say(f"{tag:<44} done in {_fmt_s(elapsed)}")
        return record

    @contextlib.contextmanager
    def _lock(self):
        self.run_dir.mkdir(parents=True, exist_ok=True)
        with open(self.run_dir / ".lock", "w") as f:
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise R900Error(f"run folder {self.run_dir} is in use by another study process") from None
            try:
                yield
            finally:
                fcntl.flock(f, fcntl.LOCK_UN)


def _cpu_seconds() -> float:
    """CPU time (user + system) of this process and of the children it has waited for.

    On a shared machine wall-clock overstates what a step costs alone; the CPU time does not.
    """
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _fmt_s(seconds: float) -> str:
    seconds = float(seconds)
    if seconds < 60:
        return f"{seconds:.1f}s"
    m, s = divmod(round(seconds), 60)
    if m < 60:
        return f"{m}m{s:02d}s"
    h, m = divmod(m, 60)
    return f"{h}h{m:02d}m"
