"""Running one stage: train its policy, collect episodes through the monitoring services, compose its
dataset (the phases of :mod:`r900ssl.collect.stages`), resumable after any interruption."""

from __future__ import annotations

import logging
import math
import signal
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from r900ssl.collect.actors import build_actor
from r900ssl.collect.clock import RobotClock
from r900ssl.collect.stages.compose import dataset_record, resolve_parts
from r900ssl.collect.stages.spec import StageSpec
from r900ssl.collect.stages.state import RunState, best_policy_stage
from r900ssl.collect.store import StageStore, write_json_atomic
from r900ssl.errors import DataError, R900Error

log = logging.getLogger(__name__)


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
        from r900ssl.collect.robot import EpisodeRunner, SimStreamSource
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
                            camera=str((self.cfg.get("policy") or {}).get("camera", "top")),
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
