import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from r900ssl.errors import ConfigError, R900Error
from r900ssl.study.graph import Step, StepFailed, StepGraph, fingerprint

SCRIPT = Path(__file__).with_name("graph_script.py")


def _run(run_dir: Path, *args: str, check: bool = True) -> subprocess.CompletedProcess:
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), str(run_dir), *args], check=False, capture_output=True, text=True
    )
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


def _executed(run_dir: Path) -> list[str]:
    return (run_dir / "exec.log").read_text().split()


def _value(run_dir: Path, step: str) -> int:
    return json.loads((run_dir / "steps" / step / "done.json").read_text())["result"]["value"]


def test_kill_9_mid_step_then_rerun_redoes_only_the_unfinished_step(tmp_path):
    proc = subprocess.Popen(
        [sys.executable, str(SCRIPT), str(tmp_path), "--block-in", "b"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    deadline = time.monotonic() + 60
    while not (tmp_path / "b.started").exists():
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline, "step b never started"
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()

    steps = tmp_path / "steps"
    assert (steps / "a" / "done.json").exists()
    assert not (steps / "b").exists(), "a killed step must not appear under its final name"
    assert (steps / ".b.partial" / "part1.txt").exists()
    a_done_mtime = (steps / "a" / "done.json").stat().st_mtime_ns
    a_value_mtime = (steps / "a" / "value.json").stat().st_mtime_ns

    out = _run(tmp_path).stdout
    assert _executed(tmp_path) == ["a", "b", "b", "c", "d"]
    assert (steps / "a" / "done.json").stat().st_mtime_ns == a_done_mtime
    assert (steps / "a" / "value.json").stat().st_mtime_ns == a_value_mtime
    assert "skip" in out.splitlines()[0] and "[1/4] a" in out
    b = json.loads((steps / "b" / "done.json").read_text())
    assert b["resumed"] is True and b["result"]["resumed"] is True
    assert b["elapsed_s"] >= 0 and b["cpu_s"] >= 0 and b["devices"] == 1
    assert not (steps / ".b.partial").exists()
    assert _value(tmp_path, "c") == 1 + 10 + 1
    events = [
        (e["event"], e["step"]) for e in map(json.loads, (tmp_path / "events.jsonl").read_text().splitlines())
    ]
    assert events[:2] == [("start", "a"), ("done", "a")]
    assert ("skip", "a") in events and events.count(("done", "b")) == 1


def test_config_change_redoes_the_step_and_its_dependants_only(tmp_path):
    _run(tmp_path)
    assert _executed(tmp_path) == ["a", "b", "c", "d"]
    d_mtime = (tmp_path / "steps" / "d" / "done.json").stat().st_mtime_ns

    _run(tmp_path)  # nothing changed: nothing runs
    assert _executed(tmp_path) == ["a", "b", "c", "d"]

    _run(tmp_path, "--param-a", "2")
    assert _executed(tmp_path)[4:] == ["a", "b", "c"]
    assert _value(tmp_path, "c") == 2 + 10 + 1
    assert (tmp_path / "steps" / "d" / "done.json").stat().st_mtime_ns == d_mtime

    _run(tmp_path, "--param-a", "2", "--param-c", "5")
    assert _executed(tmp_path)[7:] == ["c"]
    assert _value(tmp_path, "c") == 2 + 10 + 5
    assert not list((tmp_path / "steps").glob(".*")), "no partial or stale folders left behind"


def _graph(tmp_path, steps, **kw):
    import io

    return StepGraph(tmp_path, steps, stream=io.StringIO(), **kw)


def test_missing_declared_output_fails_and_nothing_appears_under_the_final_name(tmp_path):
    g = _graph(tmp_path, [Step("s", lambda ctx: None, outputs=("model.pt",))])
    with pytest.raises(StepFailed, match="step 's' did not write its declared outputs: model.pt"):
        g.run()
    assert not (tmp_path / "steps" / "s").exists()
    assert g.status() == {"s": "partial"}


def test_a_crashing_step_names_itself_and_keeps_its_traceback(tmp_path):
    def boom(ctx):
        raise ZeroDivisionError("division by zero")

    g = _graph(tmp_path, [Step("train", boom)])
    with pytest.raises(StepFailed, match=r"step 'train' failed: ZeroDivisionError: division by zero"):
        g.run()
    assert "ZeroDivisionError" in (tmp_path / "train.traceback.txt").read_text()


def test_partial_of_another_config_is_discarded(tmp_path):
    seen = []

    def fn(ctx):
        seen.append(sorted(p.name for p in ctx.out.iterdir()))
        (ctx.out / "x").write_text("1")

    partial = tmp_path / "steps" / ".s.partial"
    partial.mkdir(parents=True)
    (partial / "partial.json").write_text(json.dumps({"fingerprint": "not-this-one"}))
    (partial / "leftover").write_text("old")
    _graph(tmp_path, [Step("s", fn, config={"k": 1})]).run()
    assert seen == [["partial.json"]]


def test_redo_reruns_a_done_step_and_its_dependants(tmp_path):
    calls = []
    steps = [
        Step("a", lambda ctx: calls.append("a")),
        Step("b", lambda ctx: calls.append("b"), deps=("a",)),
        Step("c", lambda ctx: calls.append("c")),
    ]
    _graph(tmp_path, steps).run()
    _graph(tmp_path, steps).run(redo=["a"])
    assert calls == ["a", "b", "c", "a", "b"]
    with pytest.raises(ConfigError, match="cannot redo unknown step 'z'; steps: a, b, c"):
        _graph(tmp_path, steps).run(redo=["z"])


def test_targets_run_only_what_they_need(tmp_path):
    calls = []
    steps = [
        Step("a", lambda ctx: calls.append("a")),
        Step("b", lambda ctx: calls.append("b"), deps=("a",)),
        Step("c", lambda ctx: calls.append("c")),
    ]
    _graph(tmp_path, steps).run(targets=["b"])
    assert calls == ["a", "b"]


def test_graph_errors_name_the_bad_step():
    with pytest.raises(ConfigError, match="step 'b' depends on unknown step 'x'; steps: a, b"):
        StepGraph("/nonexistent", [Step("a", print), Step("b", print, deps=("x",))]).order()
    with pytest.raises(ConfigError, match="step graph has a cycle: a -> b -> a"):
        StepGraph("/nonexistent", [Step("a", print, deps=("b",)), Step("b", print, deps=("a",))]).order()
    with pytest.raises(ConfigError, match="step 'a' is defined twice"):
        StepGraph("/nonexistent", [Step("a", print), Step("a", print)])


def test_fingerprint_depends_on_config_values_not_their_python_types():
    assert fingerprint({"a": (1, 2), "p": Path("x")}) == fingerprint({"p": "x", "a": [1, 2]})
    assert fingerprint({"a": 1}) != fingerprint({"a": 2})


def test_second_process_on_the_same_run_folder_is_refused(tmp_path):
    def inner(ctx):
        with pytest.raises(R900Error, match="is in use by another study process"):
            _graph(tmp_path, [Step("y", print)]).run()

    _graph(tmp_path, [Step("x", inner)]).run()
