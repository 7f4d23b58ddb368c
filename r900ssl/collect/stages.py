"""Staged bootstrapping S1..S6 (paper Sec. IV-A, Tab. II) as a persistent, resumable state machine.

Each stage ``S_i`` runs up to four phases, and records each one in ``run_dir/state.json`` (atomic)::

    train    pi_i is trained on the stage's training set (``train_on``; none for random stages)
    collect  pi_i (or random actions) collects episodes through the monitoring services until
             ``target_successes`` successes or ``max_episodes`` episodes; every episode, successful or
             failed, becomes one file ``stages/<S>/episodes/ep_<k>.hdf5`` (seed = seed_base + k)
    compose  D_i := D'_{i-1} U D_i (Eq. 1 balancing + Eq. 2 composition), written to dataset.json
    done

A *part list* (``train_on``, ``compose``) builds a dataset from the successful episodes of earlier
stages, part by part, in order: ``{from: S1, take: 50, select: eq1}`` takes 50 of S1's successes,
chosen by ``select`` (``first``: collection order; ``eq1``: Eq. 1 against everything the earlier parts
selected; ``even``: the {1,2}E max-dispersion variant), ``{dataset: S2}`` takes stage S2's composed
D_2, and ``require: n`` fails unless ``n`` episodes are available.

Interrupted anywhere (Ctrl-C, SIGTERM, kill -9), a re-run of the same command resumes: training from
its checkpoint, collection from the first episode without a finished file (a finished file is never
rewritten; a half-written one is discarded and its episode re-run with the same seed).
"""

from __future__ import annotations

import logging
import math
import signal
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from r900ssl.collect import balance
from r900ssl.collect.actors import COLLECTORS, build_actor
from r900ssl.collect.clock import RobotClock
from r900ssl.collect.store import StageStore, read_json, write_json_atomic
from r900ssl.errors import ConfigError, DataError, R900Error, unknown_choice

log = logging.getLogger(__name__)

STATE_FORMAT = "r900ssl-collect/1"
PHASES = ("train", "collect", "compose", "done")
SUBTASKS = ("grasp", "full")
POSITION_SOURCES = ("estimated", "true")


# --------------------------------------------------------------------------------------------------
# configuration


@dataclass
class StageSpec:
    """One stage, from ``configs/stage/<name>.yaml``."""

    name: str
    subtask: str
    collector: str
    target_successes: int | None
    max_episodes: int
    seed_base: int
    max_steps: int
    train_on: list[dict] = field(default_factory=list)
    compose: list[dict] = field(default_factory=list)
    policy_from: list[str] = field(default_factory=list)

    @classmethod
    def from_config(cls, cfg) -> StageSpec:
        cfg = dict(cfg)
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(cfg) - known)
        if unknown:
            raise ConfigError(f"unknown stage key {unknown[0]!r}; choices: {', '.join(sorted(known))}")
        missing = sorted(
            {"name", "subtask", "collector", "max_episodes", "seed_base", "max_steps"} - set(cfg)
        )
        if missing:
            raise ConfigError(
                f"stage config lacks {missing[0]!r}; did you pass +stage=<name> (e.g. +stage=s1)?"
            )
        spec = cls(
            name=str(cfg["name"]),
            subtask=str(cfg["subtask"]),
            collector=str(cfg["collector"]),
            target_successes=None if cfg.get("target_successes") is None else int(cfg["target_successes"]),
            max_episodes=int(cfg["max_episodes"]),
            seed_base=int(cfg["seed_base"]),
            max_steps=int(cfg["max_steps"]),
            train_on=[dict(p) for p in cfg.get("train_on") or []],
            compose=[dict(p) for p in cfg.get("compose") or []],
            policy_from=[str(s) for s in cfg.get("policy_from") or []],
        )
        if spec.subtask not in SUBTASKS:
            raise unknown_choice("stage subtask", spec.subtask, SUBTASKS)
        if spec.collector not in COLLECTORS:
            raise unknown_choice("collector", spec.collector, COLLECTORS)
        if spec.max_episodes < 1:
            raise ConfigError(f"stage.max_episodes must be >= 1; found {spec.max_episodes}")
        if spec.target_successes is not None and spec.target_successes < 1:
            raise ConfigError(f"stage.target_successes must be >= 1 or null; found {spec.target_successes}")
        if spec.collector != "random_grasp" and not (spec.train_on or spec.policy_from):
            raise ConfigError(
                f"stage {spec.name}: collector {spec.collector!r} needs train_on or policy_from"
            )
        for part in [*spec.train_on, *spec.compose]:
            _check_part(spec.name, part)
        return spec

    @property
    def trains(self) -> bool:
        return bool(self.train_on)


_PART_KEYS = {"from", "dataset", "take", "select", "require"}


def _check_part(stage: str, part: dict) -> None:
    unknown = sorted(set(part) - _PART_KEYS)
    if unknown:
        raise ConfigError(
            f"stage {stage}: unknown part key {unknown[0]!r}; choices: {', '.join(sorted(_PART_KEYS))}"
        )
    if ("from" in part) == ("dataset" in part):
        raise ConfigError(f"stage {stage}: a part needs exactly one of 'from' or 'dataset'; found {part}")
    if part.get("select", "first") not in balance.SELECTORS:
        raise unknown_choice("balance method", part.get("select"), balance.SELECTORS)


# --------------------------------------------------------------------------------------------------
# persistent state


class RunState:
    """``run_dir/state.json``: the phase and counters of every stage. Rewritten atomically on change;
    counters are a cache, the episode files are the truth."""

    def __init__(self, run_dir: Path):
        self.path = Path(run_dir) / "state.json"
        if self.path.exists():
            data = read_json(self.path)
            if data.get("format") != STATE_FORMAT:
                raise DataError(
                    f"{str(self.path)!r} has format {data.get('format')!r}; expected {STATE_FORMAT!r}"
                )
        else:
            data = {"format": STATE_FORMAT, "stages": {}}
        self.data = data

    def stage(self, name: str) -> dict[str, Any]:
        return self.data["stages"].get(name, {})

    def update(self, name: str, **values) -> None:
        self.data["stages"].setdefault(name, {}).update(values)
        write_json_atomic(self.path, self.data)


# --------------------------------------------------------------------------------------------------
# datasets (balancing + composition)


def _positions(summaries: list[dict], source: str) -> np.ndarray:
    """(n, 2) green start positions (x, y); ``estimated`` falls back to the truth when not tracked."""
    out = []
    for s in summaries:
        est = s.get("green_start_est")
        p = est if source == "estimated" and est is not None else s["green_start"]
        out.append(np.asarray(p, float)[:2])
    return np.asarray(out, float).reshape(-1, 2)


def successes(run_dir: Path, stage: str) -> list[dict]:
    return [s for s in StageStore(run_dir, stage).summaries() if s["success"]]


def resolve_parts(run_dir: Path, owner: str, parts: list[dict], positions: str = "estimated") -> list[dict]:
    """Build a dataset from a part list (see the module docstring); -> episode summaries, in order."""
    if positions not in POSITION_SOURCES:
        raise unknown_choice("balance positions", positions, POSITION_SOURCES)
    chosen: list[dict] = []
    for part in parts:
        if "dataset" in part:
            path = StageStore(run_dir, part["dataset"]).dataset_path
            if not path.exists():
                raise R900Error(
                    f"stage {owner} needs the composed dataset of stage {part['dataset']}; "
                    f"run +stage={part['dataset'].lower()} first ({str(path)!r} is missing)"
                )
            pool = read_json(path)["episodes"]
        else:
            src = str(part["from"])
            pool = successes(run_dir, src)
        need = part.get("require")
        label = part.get("dataset") or part.get("from")
        if need is not None and len(pool) < int(need):
            raise R900Error(
                f"stage {owner} needs {need} successful episodes of {label}; found {len(pool)} "
                f"(collect more: re-run +stage={str(label).lower()} with a higher target, e.g. "
                f"budget.random_successes={need})"
            )
        take = len(pool) if part.get("take") is None else int(part["take"])
        method = part.get("select", "first")
        ref = _positions(chosen, positions) if chosen else np.zeros((0, 2))
        idx = balance.select(method, _positions(pool, positions), ref, take) if pool else []
        chosen.extend(pool[int(i)] for i in idx)
    return chosen


def dataset_record(episodes: list[dict], positions: str) -> dict[str, Any]:
    p = _positions(episodes, positions)
    return {
        "episodes": episodes,
        "l1_avg": balance.l1_avg(p) if len(p) else 0.0,
        "positions": positions,
        "count": len(episodes),
    }


# --------------------------------------------------------------------------------------------------
# running a stage


class _Interrupted(Exception):
    pass


@contextmanager
def _sigterm_as_interrupt():
    """SIGTERM behaves like Ctrl-C: the episode in flight is dropped (its temp file removed)."""

    def handler(signum, frame):
        raise _Interrupted(f"signal {signum}")

    try:
        old = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


@contextmanager
def _interrupt_as_keyboard():
    try:
        yield
    except _Interrupted as err:
        raise KeyboardInterrupt(str(err)) from None


def best_policy_stage(run_dir: Path, candidates: list[str], state: RunState) -> str:
    """The finished stage among ``candidates`` whose policy collected with the highest success rate."""
    rates = {}
    for name in candidates:
        st = state.stage(name)
        if st.get("phase") == "done" and st.get("episodes"):
            rates[name] = st["successes"] / st["episodes"]
    if not rates:
        raise R900Error(
            f"no finished stage among {candidates} to take the policy from; run one of them first"
        )
    return max(candidates, key=lambda n: (rates.get(n, -1.0), -candidates.index(n)))


class StageRunner:
    """Runs one stage in ``run_dir``: ``StageRunner(spec, cfg, run_dir).run()``.

    ``cfg`` is the collect config (``services``, ``sim``, ``clock``, ``policy``, ``balance``).
    """

    def __init__(self, spec: StageSpec, cfg, run_dir: str | Path, train_fn=None, faults=None, on_frame=None):
        self.spec = spec
        self.cfg = cfg
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.store = StageStore(self.run_dir, spec.name)
        self.state = RunState(self.run_dir)
        self.clock = RobotClock(**dict(cfg.get("clock") or {}))
        self.positions = str((cfg.get("balance") or {}).get("positions", "estimated"))
        self._train_fn = train_fn
        self._faults = faults
        self._on_frame = on_frame
        self.supervisor_events: list[dict] = []

    # --- phases ---------------------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        st = self.state.stage(self.spec.name)
        phase = st.get("phase") or ("train" if self.spec.trains else "collect")
        if phase == "done" and not self._collection_complete():
            phase = "collect"  # the target was raised since: collect more, then compose again
        with _sigterm_as_interrupt(), _interrupt_as_keyboard():
            if phase == "train":
                self._train()
                phase = "collect"
            if phase == "collect":
                self.state.update(self.spec.name, phase="collect")
                self._collect()
                phase = "compose"
            if phase == "compose":
                self.state.update(self.spec.name, phase="compose")
                self._compose()
        self.state.update(self.spec.name, phase="done")
        return self.state.stage(self.spec.name)

    def _train(self) -> None:
        self.state.update(self.spec.name, phase="train")
        if self.store.policy_path.exists():
            return  # trained before an interruption
        episodes = resolve_parts(self.run_dir, self.spec.name, self.spec.train_on, self.positions)
        if not episodes:
            raise R900Error(
                f"stage {self.spec.name}: the training set is empty (train_on={self.spec.train_on})"
            )
        record = dataset_record(episodes, self.positions)
        write_json_atomic(self.store.root / "train_set.json", record)
        train = self._train_fn
        if train is None:
            from r900ssl.collect.training import train_stage_policy as train
        train(
            [e["path"] for e in episodes],
            self.store.policy_path,
            self.store.train_dir,
            self.cfg.get("policy"),
        )
        self.state.update(
            self.spec.name,
            train_l1_avg=record["l1_avg"],
            train_count=record["count"],
            policy=str(self.store.policy_path),
        )

    def _policy(self):
        if self.spec.collector == "random_grasp":
            return None, None
        from r900ssl.policies.base import load_policy

        source = self.spec.name
        if self.spec.policy_from:
            source = best_policy_stage(self.run_dir, self.spec.policy_from, self.state)
        path = StageStore(self.run_dir, source).policy_path
        if not path.exists():
            raise R900Error(
                f"stage {self.spec.name} needs the policy of stage {source}; {str(path)!r} is missing"
            )
        return load_policy(path), source

    def _counts(self) -> tuple[int, int, float]:
        s = self.store.summaries()
        return len(s), sum(x["success"] for x in s), sum(x["robot_seconds"] for x in s)

    def _collection_complete(self) -> bool:
        n, ok, _ = self._counts()
        return self._stop(n, ok)

    def _stop(self, n: int, ok: int) -> bool:
        t = self.spec.target_successes
        return n >= self.spec.max_episodes or (t is not None and ok >= t)

    def _collect(self) -> None:
        from r900ssl.collect.services.robot import EpisodeRunner, SimStreamSource
        from r900ssl.collect.services.supervisor import Supervisor
        from r900ssl.sim.gl import preload_triton

        preload_triton()  # before the first EGL context: a later stage trains a policy in this process
        removed = self.store.clean()
        if removed:
            log.info("stage %s: removed %d half-written episode file(s)", self.spec.name, len(removed))
        k = self.store.next_index()
        n, ok, seconds = self._counts()
        if self._stop(n, ok):
            return
        policy, policy_stage = self._policy()
        sim = dict(self.cfg.get("sim") or {})
        svc = dict(self.cfg.get("services") or {})
        source = SimStreamSource(
            subtask=self.spec.subtask,
            image_size=int(sim.get("image_size", 64)),
            max_steps=self.spec.max_steps,
            offsamples=int(sim.get("offsamples", 0)),
        )
        from tqdm import tqdm

        from r900ssl.collect.services import build_service_specs

        total = self.spec.target_successes or self.spec.max_episodes
        bar = tqdm(
            total=total,
            initial=ok if self.spec.target_successes else n,
            disable=None,
            desc=f"{self.spec.name} {'successes' if self.spec.target_successes else 'episodes'}",
        )
        try:
            with Supervisor(
                build_service_specs(svc),
                transport=str(svc.get("transport", "inproc")),
                address=str(svc.get("address", "tcp://127.0.0.1")),
                heartbeat_s=float(svc.get("heartbeat_s", 0.1)),
                stall_timeout_s=float(svc.get("stall_timeout_s", 2.0)),
                faults=self._faults,
            ) as sup:
                runner = EpisodeRunner(
                    sup.transport_client,
                    sup,
                    ack_timeout_s=float(svc.get("ack_timeout_s", 0.5)),
                    on_frame=self._on_frame,
                )
                try:
                    while not self._stop(n, ok):
                        seed = self.spec.seed_base + k
                        actor = build_actor(
                            self.spec.collector,
                            seed,
                            policy,
                            drop_region=str(sim.get("drop_region", "near_red")),
                            drop_radius=float(sim.get("drop_radius", 0.042)),
                            sample_half=sim.get("random_sample_half"),
                        )
                        rec = runner.run(
                            f"{self.spec.name}/{k}",
                            source,
                            actor,
                            seed,
                            self.spec.subtask,
                            self.spec.max_steps,
                            options=start_options(sim, seed),
                        )
                        self._write(k, seed, rec, policy_stage)
                        n, k = n + 1, k + 1
                        ok += int(rec.success)
                        seconds += self.clock.episode_seconds(len(rec))
                        self.state.update(
                            self.spec.name,
                            episodes=n,
                            successes=ok,
                            robot_seconds=seconds,
                            policy_stage=policy_stage,
                            restarts=len(sup.events),
                        )
                        bar.update(int(rec.success) if self.spec.target_successes else 1)
                finally:
                    runner.close()
                    self.supervisor_events = list(sup.events)
        except _Interrupted as err:
            raise KeyboardInterrupt(str(err)) from None
        finally:
            bar.close()
            source.close()

    def _write(self, k: int, seed: int, rec, policy_stage: str | None) -> None:
        from r900ssl.data.episodes import Episode, EpisodeWriter

        truth0 = rec.truth[0] if rec.truth else {}
        track0 = rec.tracks[0] if rec.tracks else {}
        truth_last = rec.truth[-1] if rec.truth else {}
        meta = {
            "robot_seconds": self.clock.episode_seconds(len(rec)),
            "reason": rec.reason,
            "collector": self.spec.collector,
            "policy_stage": policy_stage,
            "green_start_est": track0.get("green_xy"),
            "red_start_est": track0.get("red_xy"),
            "grasped": bool(rec.flags[:, 0].any()),
            "replays": rec.replays,
            "k": k,
            # Simulator ground truth, for checking the services' labels only (never used as a label).
            "truth": {
                "success": bool(truth_last.get("success", False)),
                "grasped": bool(any(t.get("grasped", False) for t in rec.truth)),
                "stacked": bool(truth_last.get("stacked", False)),
            },
            "grasp_xy": _grasp_xy(rec),
        }
        attrs = {
            "success": bool(rec.success),
            "task": "stack_two_layer",
            "subtask": self.spec.subtask,
            "stage": self.spec.name,
            "seed": int(seed),
            "green_start": np.asarray(truth0.get("green_start", [math.nan] * 3), float),
            "red_start": np.asarray(truth0.get("red_start", [math.nan] * 3), float),
            "meta": meta,
        }
        ep = Episode(
            name=f"{self.spec.name}_{k:06d}",
            top_rgb=rec.top_rgb,
            bottom_rgb=rec.bottom_rgb,
            proprio=rec.proprio,
            actions=rec.actions,
            flags=rec.flags,
            attrs=attrs,
        )
        path = self.store.episode_path(k)
        if path.exists():  # never rewrite a finished episode
            raise DataError(f"episode file {str(path)!r} exists already; refusing to overwrite it")
        path.parent.mkdir(parents=True, exist_ok=True)
        with EpisodeWriter(path) as w:
            w.write(ep)

    def _compose(self) -> None:
        parts = self.spec.compose or [{"from": self.spec.name}]
        episodes = resolve_parts(self.run_dir, self.spec.name, parts, self.positions)
        record = dataset_record(episodes, self.positions)
        write_json_atomic(self.store.dataset_path, record)
        self.state.update(
            self.spec.name,
            dataset=str(self.store.dataset_path),
            l1_avg=record["l1_avg"],
            dataset_count=record["count"],
            finished=time.time(),
        )


START_STREAM = 0x57A7  # SeedSequence word of the start-region draws (independent of env and actor)


def start_options(sim: dict, seed: int) -> dict | None:
    """Reset options placing the cubes: ``sim.green_region: [cx, cy, half]`` draws green uniformly in
    that square, ``sim.red_start: [x, y]`` fixes red; both null (default): the simulator's own uniform
    starts over the whole workspace, as in the paper."""
    region, red = sim.get("green_region"), sim.get("red_start")
    if region is None and red is None:
        return None
    options = {}
    if region is not None:
        cx, cy, half = (float(v) for v in region)
        rng = np.random.default_rng([int(seed), START_STREAM])
        options["green_start"] = (cx + rng.uniform(-half, half), cy + rng.uniform(-half, half))
    if red is not None:
        options["red_start"] = tuple(float(v) for v in red)
    return options


def _grasp_xy(rec) -> list[float] | None:
    """Where the arm first closed the gripper (the collecting policy's predicted pick-up, Fig. 5 row 3)."""
    closed = np.nonzero(rec.actions[:, 4] < 0.5)[0]
    if not len(closed):
        return None
    return rec.proprio[closed[0], :2].astype(float).tolist()
