"""Stage configs, dataset composition (Eq. 1 / Eq. 2) and the persistent stage state machine."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from r900ssl.cli import CONFIG_DIR
from r900ssl.collect import balance
from r900ssl.collect.run import stage_configs, stage_names
from r900ssl.collect.stages import RunState, StageRunner, StageSpec, resolve_parts
from r900ssl.collect.store import StageStore
from r900ssl.data.episodes import EpisodeReader
from r900ssl.errors import ConfigError, DataError, R900Error
from tests._helpers.stage_files import fake_stage_episode

REPO = Path(__file__).resolve().parents[2]
TINY = ["sim.image_size=48", "report=false", "budget.random_successes=1000", "budget.max_episodes=6"]


def _cfg(overrides):
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
        return compose("collect", overrides=overrides)


def test_every_stage_config_composes_and_validates():
    names = stage_names()
    assert names == sorted(["s1", "s2", "s3_12", "s3_12E", "s3_1", "s4", "s5", "s6_45", "s6_45E", "s6_4"])
    cfg = _cfg([])
    specs = [StageSpec.from_config(OmegaConf.to_container(s, resolve=True)) for s in stage_configs(cfg)]
    assert [s.name for s in specs] == [
        "S1",
        "S2",
        "S3_12",
        "S3_12E",
        "S3_1",
        "S4",
        "S5",
        "S6_45",
        "S6_45E",
        "S6_4",
    ]
    by = {s.name: s for s in specs}
    assert by["S1"].target_successes == 100 and by["S1"].compose == [{"from": "S1", "take": 50}]
    assert by["S3_12E"].train_on == [{"from": "S2", "take": 50}, {"from": "S1", "take": 50, "select": "even"}]
    assert by["S3_1"].train_on[0]["require"] == 100 and by["S3_1"].max_episodes == 100
    assert by["S4"].policy_from == ["S3_12", "S3_12E", "S3_1"] and by["S4"].subtask == "full"
    # The three variants of a stage share their cube starts (paired comparison).
    assert by["S3_12"].seed_base == by["S3_12E"].seed_base == by["S3_1"].seed_base
    one = _cfg(["+stage=s2", "budget.take=7"])
    (s2,) = stage_configs(one)
    assert s2.name == "S2" and OmegaConf.to_container(s2, resolve=True)["compose"][1]["take"] == 7


def test_bad_stage_configs_name_the_problem():
    base = {
        "name": "S9",
        "subtask": "grasp",
        "collector": "random_grasp",
        "max_episodes": 3,
        "seed_base": 0,
        "max_steps": 5,
    }
    with pytest.raises(ConfigError, match="unknown stage key 'trget'; choices: "):
        StageSpec.from_config({**base, "trget": 1})
    with pytest.raises(
        ConfigError, match="unknown collector 'randm'; choices: policy, policy_then_random_drop"
    ):
        StageSpec.from_config({**base, "collector": "randm"})
    with pytest.raises(ConfigError, match="collector 'policy' needs train_on or policy_from"):
        StageSpec.from_config({**base, "collector": "policy"})
    with pytest.raises(ConfigError, match="stage config lacks 'max_episodes'; did you pass \\+stage=<name>"):
        StageSpec.from_config({k: v for k, v in base.items() if k != "max_episodes"})
    with pytest.raises(ConfigError, match="unknown balance method 'top'"):
        StageSpec.from_config({**base, "compose": [{"from": "S9", "select": "top"}]})
    with pytest.raises(ConfigError, match="unknown stage 'S7' in sequence; choices: s1, s2"):
        stage_configs(_cfg(["sequence=[S7]"]))


def test_composition_follows_eq1_and_the_part_order(tmp_path):
    rng = np.random.default_rng(3)
    s1 = rng.uniform(-0.05, 0.05, (9, 2))
    s2 = rng.uniform(-0.05, 0.0, (5, 2))
    for k, xy in enumerate(s1):
        fake_stage_episode(tmp_path, "S1", k, xy, success=k != 4)  # episode 4 failed: never selected
    for k, xy in enumerate(s2):
        fake_stage_episode(tmp_path, "S2", k, xy, success=True)
    parts = [{"from": "S2", "take": 3}, {"from": "S1", "take": 4, "select": "eq1"}]
    chosen = resolve_parts(tmp_path, "S3", parts)
    assert [c["k"] for c in chosen[:3]] == [0, 1, 2]
    pool = [k for k in range(9) if k != 4]
    expect = balance.select_eq1(s1[pool], s2[:3], 4)
    assert [c["k"] for c in chosen[3:]] == [pool[i] for i in expect]
    even = resolve_parts(tmp_path, "S3", [parts[0], {"from": "S1", "take": 4, "select": "even"}])
    assert [c["k"] for c in even[3:]] == [pool[i] for i in balance.select_even(s1[pool], s2[:3], 4)]
    with pytest.raises(
        R900Error,
        match="stage S3 needs 20 successful episodes of S1; found 8 .collect more: re-run \\+stage=s1",
    ):
        resolve_parts(tmp_path, "S3", [{"from": "S1", "require": 20}])
    with pytest.raises(R900Error, match="needs the composed dataset of stage S2; run \\+stage=s2 first"):
        resolve_parts(tmp_path, "S3", [{"dataset": "S2"}])


def test_store_refuses_gaps_and_cleans_half_written_files(tmp_path):
    fake_stage_episode(tmp_path, "S1", 0, (0.0, 0.0), True)
    store = StageStore(tmp_path, "S1")
    (store.episodes_dir / "ep_000001.hdf5.tmp-123-abc").write_bytes(b"partial")
    assert store.next_index() == 1
    assert [p.name for p in store.clean()] == ["ep_000001.hdf5.tmp-123-abc"]
    fake_stage_episode(tmp_path, "S1", 2, (0.0, 0.0), True)
    with pytest.raises(DataError, match="episode file ep_000001.hdf5 is missing but later ones exist"):
        store.next_index()


def test_state_machine_runs_phases_and_collects_more_when_the_target_grows(tmp_path):
    cfg = _cfg(["+stage=s1", f"output={tmp_path}", *TINY[:-1], "budget.max_episodes=3"])
    spec = StageSpec.from_config(OmegaConf.to_container(cfg.stage, resolve=True))
    st = StageRunner(spec, cfg, tmp_path).run()
    assert st["phase"] == "done" and st["episodes"] == 3
    assert json.loads((tmp_path / "state.json").read_text())["stages"]["S1"]["phase"] == "done"
    first = {p.name: p.stat().st_mtime_ns for p in StageStore(tmp_path, "S1").episodes_dir.iterdir()}
    # Raising the cap re-opens collection; finished files are left untouched.
    spec.max_episodes = 4
    st = StageRunner(spec, cfg, tmp_path).run()
    files = sorted(StageStore(tmp_path, "S1").episodes_dir.iterdir())
    assert st["episodes"] == 4 and [p.name for p in files] == [f"ep_{k:06d}.hdf5" for k in range(4)]
    assert all(first[p.name] == p.stat().st_mtime_ns for p in files[:3])
    r = EpisodeReader(files[3])
    attrs = r.attrs(r.names()[0])
    assert attrs["stage"] == "S1" and attrs["seed"] == spec.seed_base + 3 and attrs["subtask"] == "grasp"
    assert attrs["meta"]["robot_seconds"] == pytest.approx(r.num_frames(r.names()[0]) * 0.1 + 50.0)
    assert RunState(tmp_path).stage("S1")["robot_seconds"] == pytest.approx(
        sum(s["robot_seconds"] for s in StageStore(tmp_path, "S1").summaries())
    )


def _spawn(run_dir, extra=()):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(
        [sys.executable, "-m", "r900ssl.collect", "+stage=s1", f"output={run_dir}", *TINY, *extra],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )


def _wait_for_files(run_dir, n, proc, timeout=120):
    d = StageStore(run_dir, "S1").episodes_dir
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if d.is_dir() and len(list(d.glob("ep_*.hdf5"))) >= n:
            return
        if proc.poll() is not None:
            raise AssertionError(proc.stdout.read().decode()[-2000:])
        time.sleep(0.05)
    raise AssertionError(f"fewer than {n} episode files after {timeout} s")


@pytest.mark.slow
def test_resume_after_sigterm_and_kill_neither_loses_nor_duplicates_episodes(tmp_path):
    proc = _spawn(tmp_path)
    _wait_for_files(tmp_path, 2, proc)
    proc.send_signal(signal.SIGTERM)  # like Ctrl-C / a scheduler's preemption
    proc.wait(timeout=60)
    assert proc.returncode != 0
    store = StageStore(tmp_path, "S1")
    assert not [p for p in store.episodes_dir.iterdir() if ".tmp-" in p.name]
    assert RunState(tmp_path).stage("S1")["phase"] == "collect"
    kept = {p.name: p.stat().st_ino for p in store.episodes_dir.glob("ep_*.hdf5")}

    proc = _spawn(tmp_path)
    _wait_for_files(tmp_path, min(len(kept) + 2, 5), proc)
    proc.kill()  # kill -9: no clean-up at all
    proc.wait(timeout=60)

    proc = _spawn(tmp_path)
    out = proc.communicate(timeout=300)[0].decode()
    assert proc.returncode == 0, out[-2000:]
    files = sorted(store.episodes_dir.iterdir())
    assert [p.name for p in files] == [f"ep_{k:06d}.hdf5" for k in range(6)]
    assert all(p.stat().st_ino == kept[p.name] for p in files if p.name in kept)  # never rewritten
    seeds = [EpisodeReader(p).attrs(f"S1_{k:06d}")["seed"] for k, p in enumerate(files)]
    assert seeds == [1_000_000 + k for k in range(6)]
    st = RunState(tmp_path).stage("S1")
    assert st["phase"] == "done" and st["episodes"] == 6
