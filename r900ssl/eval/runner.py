"""Success-rate evaluation: N rollouts from seeded, varied starts, in parallel worker processes.

``SimRunner(task, n_rollouts=20, seed=0, workers=2).run(policy) -> dict`` (Diffusion Policy's env-runner
interface: any policy runs in any runner). R900 Sec. IV-C evaluates every policy "20 times with varied
initial cube positions"; the start list is deterministic given ``seed`` (the simulator draws both cube
positions from each rollout's own seed), or explicit positions can be given.

Workers are separate processes (``forkserver`` by default): each loads the policy from a checkpoint file, builds its
own simulator, and takes rollouts from a queue. A rollout that raises is reported with its seed and
error; a worker that dies (segfault, ``os._exit``, out of memory) is reported with the seed it was
running and its exit code, and is replaced; either way the evaluation goes on. Crashed rollouts are
listed and *excluded* from the success rates (``trials`` counts completed rollouts only).
"""

from __future__ import annotations

import collections
import json
import logging
import multiprocessing as mp
import multiprocessing.connection as mp_connection
import os
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from r900ssl.errors import ConfigError, R900Error
from r900ssl.eval.metrics import success_rate
from r900ssl.eval.rollout import DEFAULT_ENV_FACTORY, resolve_factory, run_rollout, task_metrics
from r900ssl.io import to_plain

log = logging.getLogger(__name__)

# A worker that dies this many times without having started a rollout means the setup is broken.
_MAX_IDLE_DEATHS = 3


def rollout_starts(n: int, seed: int = 0, positions: list[dict] | None = None) -> list[dict[str, Any]]:
    """``n`` starts ``{"seed": s}``, the seeds drawn from ``seed`` (same list every time).

    ``positions`` (optional, list of ``{"green_start": (x, y), "red_start": (x, y)}``) fixes the cube
    positions of the first rollouts, e.g. the starts of a set of demonstrations.
    """
    if int(n) < 1:
        raise ConfigError(f"n_rollouts must be >= 1; found {n}")
    seeds = np.random.default_rng(seed).choice(2**31 - 1, size=int(n), replace=False)
    starts = [{"seed": int(s)} for s in seeds]
    for start, pos in zip(starts, positions or []):
        start.update({k: [float(v) for v in pos[k][:2]] for k in ("green_start", "red_start") if k in pos})
    return starts


def _worker(slot: int, spec: dict[str, Any], conn) -> None:
    """Worker process: load the policy, build the env, then run the rollouts the parent sends.

    Each worker talks to the parent over its own pipe (no lock shared with other workers), so a worker
    that dies mid-message cannot block the others.
    """
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        import torch

        torch.set_num_threads(1)
        from r900ssl.policies.base import load_policy

        policy = load_policy(spec["policy_path"])
        env = resolve_factory(spec["env_factory"])(spec["task"], **spec["env_kwargs"])
    except BaseException as err:  # noqa: BLE001 - reported to the parent, which stops cleanly
        conn.send(("fatal", None, f"{type(err).__name__}: {err}"))
        return
    try:
        conn.send(("ready", None, None))
        while (item := conn.recv()) is not None:
            index, start, video_path = item
            try:
                message = ("done", index, run_rollout(policy, env, spec["task"], start, video_path,
                                                      camera=spec["camera"]))
            except Exception as err:  # noqa: BLE001 - one bad rollout must not stop the others
                last = traceback.extract_tb(err.__traceback__)[-1]
                where = f"{Path(last.filename).name}:{last.lineno}"
                message = ("error", index, f"{type(err).__name__}: {err} ({where})")
            conn.send(message)
    except (EOFError, BrokenPipeError):
        pass  # the parent has finished (or gone): nothing left to do
    finally:
        env.close()


class RolloutLog:
    """``rollouts.jsonl``: one line per finished rollout, appended (and fsynced) as each one ends, so a kill
    or a later write error loses none; a rerun with the same settings continues from it.

    The first line records the settings (task, environment, policy); a log written with other settings
    is refused with one line naming the first differing one."""

    def __init__(self, path: str | os.PathLike, settings: dict[str, Any]):
        self.path = Path(path)
        self.settings = to_plain(settings)

    def finished(self, starts: list[dict]) -> dict[int, dict]:
        """Completed rollouts recorded earlier whose index and seed match ``starts``."""
        if not self.path.exists():
            return {}
        lines = self.path.read_text().splitlines()
        records = []
        for line in lines:
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:
                continue  # a line cut off by a kill
        if records and "settings" in records[0]:
            old = records[0]["settings"]
            if old != self.settings:
                key = next(k for k in sorted(set(old) | set(self.settings)) if old.get(k) != self.settings.get(k))
                raise ConfigError(
                    f"{self.path} holds rollouts of another evaluation ({key}: {old.get(key)!r} -> "
                    f"{self.settings.get(key)!r}); use a new run_dir or delete that file"
                )
        done = {}
        for r in records[1:]:
            i = r.get("index")
            if isinstance(i, int) and 0 <= i < len(starts) and r.get("seed") == starts[i]["seed"]:
                done[i] = r
        return done

    def add(self, record: dict[str, Any]) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        new = not self.path.exists() or self.path.stat().st_size == 0
        cut = not new and not self.path.read_bytes().endswith(b"\n")
        with self.path.open("a") as f:
            if cut:
                f.write("\n")  # end the line a kill cut off, so the next record stands on its own
            if new:
                f.write(json.dumps({"settings": self.settings}) + "\n")
            f.write(json.dumps(to_plain(record)) + "\n")
            f.flush()
            os.fsync(f.fileno())


class SimRunner:
    """Runs a policy ``n_rollouts`` times in the simulator and reports the task's success rates.

    Args:
        task: ``stack_two_layer`` or ``stack_extended``.
        n_rollouts: number of rollouts (the paper: 20).
        seed: draws the rollout seeds (hence the start positions).
        workers: worker processes; 0 runs in this process (no crash isolation).
        image_size: simulator render size (the demonstrations' frame size).
        max_steps: episode limit (None: the environment's default).
        positions: optional explicit cube starts for the first rollouts.
        video_dir / n_videos: write mp4s of the first ``n_videos`` rollouts there.
        env_factory: ``"module:function"`` building ``env = f(task, image_size=, cameras=, max_steps=)``.
        starts: explicit start list (``[{"seed": s, "green_start"?: .., "red_start"?: ..}]``), replacing the
            seeded draw; e.g. a demonstration's ``seed`` attribute reproduces its start exactly.
        env_options: further keyword arguments of the env factory (e.g. a task config's ``gripper_max_gap``).
        log_path / log_settings: a :class:`RolloutLog` (``rollouts.jsonl``) that records each finished rollout
            and lets a rerun skip those already done; ``log_settings`` (e.g. the policy's path) join the
            task and environment settings a rerun must match.
        camera: the camera the policy was trained on (its checkpoint's ``camera``); the only one rendered.
        start_method: multiprocessing start method; ``forkserver`` (default) imports torch once in a
            clean server process and forks workers from it, ``spawn`` starts each from scratch.
    """

    def __init__(
        self,
        task: str = "stack_two_layer",
        n_rollouts: int = 20,
        seed: int = 0,
        workers: int = 2,
        image_size: int = 128,
        max_steps: int | None = None,
        positions: list[dict] | None = None,
        video_dir: str | os.PathLike | None = None,
        n_videos: int = 0,
        env_factory: str = DEFAULT_ENV_FACTORY,
        work_dir: str | os.PathLike | None = None,
        start_method: str = "forkserver",
        starts: list[dict] | None = None,
        env_options: dict[str, Any] | None = None,
        log_path: str | os.PathLike | None = None,
        log_settings: dict[str, Any] | None = None,
        camera: str = "top",
    ):
        self.metrics = task_metrics(task)
        self.camera = str(camera)  # the environment names the choices if it renders no such camera
        if start_method not in mp.get_all_start_methods():
            raise ConfigError(
                f"unknown start_method {start_method!r}; choices: {', '.join(mp.get_all_start_methods())}"
            )
        self.start_method = start_method
        if int(workers) < 0:
            raise ConfigError(f"workers must be >= 0; found {workers}")
        self.task = task
        self.starts = [dict(s) for s in starts] if starts else rollout_starts(n_rollouts, seed, positions)
        self.seed = int(seed)
        self.workers = min(int(workers), len(self.starts))
        self.env_kwargs = {
            **dict(env_options or {}),
            "image_size": int(image_size),
            "cameras": (camera,),
            "max_steps": max_steps,
        }
        self.video_dir = Path(video_dir) if video_dir else None
        self.n_videos = int(n_videos) if self.video_dir else 0
        self.env_factory = env_factory
        self.work_dir = Path(work_dir) if work_dir else None
        settings = {"task": task, "env_kwargs": self.env_kwargs, "env_factory": env_factory, **(log_settings or {})}
        self.log = RolloutLog(log_path, settings) if log_path else None
        self._done: dict[int, dict] = {}

    def _video_path(self, index: int) -> str | None:
        if self.video_dir is None or index >= self.n_videos:
            return None
        return str(self.video_dir / f"rollout_{index:03d}_seed{self.starts[index]['seed']}.mp4")

    # --- the runner interface -------------------------------------------------------------------
    def run(self, policy) -> dict[str, Any]:
        """Roll out ``policy`` (a Policy object or a checkpoint path) and summarise (see :func:`summarise`)."""
        t0 = time.perf_counter()
        self._done = self.log.finished(self.starts) if self.log is not None else {}
        if self._done:
            log.info("%d of %d rollouts already in %s", len(self._done), len(self.starts), self.log.path)
        if len(self._done) == len(self.starts):
            rollouts, crashes = [self._done[i] for i in sorted(self._done)], []
        elif self.workers == 0:
            rollouts, crashes = self._run_inline(policy)
        else:
            rollouts, crashes = self._run_workers(policy)
        return summarise(
            self.task,
            self.metrics,
            rollouts,
            crashes,
            seed=self.seed,
            wall_s=time.perf_counter() - t0,
            workers=self.workers,
        )

    def _run_inline(self, policy) -> tuple[list[dict], list[dict]]:
        from r900ssl.policies.base import load_policy

        if isinstance(policy, (str, os.PathLike)):
            policy = load_policy(policy)
        policy.eval()
        env = resolve_factory(self.env_factory)(self.task, **self.env_kwargs)
        done = self._done
        rollouts, crashes = [done[i] for i in sorted(done)], []
        try:
            todo = [i for i in range(len(self.starts)) if i not in done]
            for i in tqdm(todo, desc=f"rollouts {self.task}", unit="ep", disable=None):
                start = self.starts[i]
                try:
                    record = {"index": i, **run_rollout(policy, env, self.task, start, self._video_path(i),
                                                        camera=self.camera)}
                except Exception as err:  # noqa: BLE001
                    crashes.append({"index": i, "seed": start["seed"], "error": f"{type(err).__name__}: {err}"})
                    continue
                self._record(record)
                rollouts.append(record)
        finally:
            env.close()
        return sorted(rollouts, key=lambda r: r["index"]), crashes

    def _record(self, record: dict[str, Any]) -> None:
        if self.log is not None:
            self.log.add(record)

    def _run_workers(self, policy) -> tuple[list[dict], list[dict]]:
        if self.work_dir is not None:
            self.work_dir.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=self.work_dir, prefix="eval-policy-") as tmp:
            if isinstance(policy, (str, os.PathLike)):
                policy_path = str(policy)
            else:
                policy_path = str(policy.save(Path(tmp) / "policy.pt"))
            preload = [] if isinstance(policy, (str, os.PathLike)) else [type(policy).__module__]
            spec = {
                "policy_path": policy_path,
                "task": self.task,
                "env_kwargs": self.env_kwargs,
                "camera": self.camera,
                "env_factory": self.env_factory,
                "preload": preload,
            }
            return self._pool(spec)

    def _pool(self, spec: dict[str, Any]) -> tuple[list[dict], list[dict]]:
        ctx = mp.get_context(self.start_method)
        if self.start_method == "forkserver":
            # The server imports torch once; each worker (and each replacement) is a cheap fork of it
            # that shares no MuJoCo / OpenGL / CUDA state with this process.
            ctx.set_forkserver_preload(["torch", "r900ssl.eval.rollout", "r900ssl.policies.base", *spec["preload"]])
        done = self._done
        pending = collections.deque(i for i in range(len(self.starts)) if i not in done)
        workers: dict[int, tuple[Any, Any]] = {}  # slot -> (process, parent end of its pipe)
        assigned: dict[int, int | None] = {}  # slot -> rollout index it is running
        rollouts: dict[int, dict] = dict(done)
        crashes: dict[int, dict] = {}
        idle_deaths = 0
        total = len(self.starts)

        def spawn(slot: int) -> None:
            parent_end, child_end = ctx.Pipe(duplex=True)
            p = ctx.Process(target=_worker, args=(slot, spec, child_end), daemon=True)
            p.start()
            child_end.close()
            workers[slot], assigned[slot] = (p, parent_end), None

        def feed(slot: int) -> None:
            conn = workers[slot][1]
            if pending:
                index = pending.popleft()
                assigned[slot] = index
                conn.send((index, self.starts[index], self._video_path(index)))
            else:
                assigned[slot] = None
                conn.send(None)

        def crashed(index: int, error: str) -> None:
            crashes[index] = {"index": index, "seed": self.starts[index]["seed"], "error": error}
            bar.update(1)

        for slot in range(min(self.workers, len(pending))):
            spawn(slot)
        bar = tqdm(total=total, initial=len(done), desc=f"rollouts {self.task} ({self.workers} workers)", unit="ep",
                   disable=None)
        try:
            while len(rollouts) + len(crashes) < total:
                if not workers:
                    spawn(0)
                by_conn = {conn: slot for slot, (_, conn) in workers.items()}
                by_sentinel = {p.sentinel: slot for slot, (p, _) in workers.items()}
                for ready in mp_connection.wait([*by_conn, *by_sentinel], timeout=5.0):
                    slot = by_conn.get(ready, by_sentinel.get(ready))
                    if slot not in workers:
                        continue
                    p, conn = workers[slot]
                    try:
                        kind, index, payload = conn.recv() if ready is conn else (None, None, None)
                    except (EOFError, OSError):
                        kind, index, payload = None, None, None
                    if kind == "fatal":
                        raise R900Error(f"evaluation worker could not start: {payload}")
                    if kind in ("ready", "done", "error"):
                        if kind == "done":
                            rollouts[index] = {"index": index, **payload}
                            self._record(rollouts[index])
                            bar.update(1)
                        elif kind == "error":
                            crashed(index, payload)
                        feed(slot)
                        continue
                    # The worker died: report the rollout it held, replace it if work is left.
                    p.join(timeout=5)
                    conn.close()
                    del workers[slot]
                    index = assigned.pop(slot, None)
                    if index is not None:
                        crashed(index, f"worker process died (exit code {p.exitcode})")
                    else:
                        idle_deaths += 1
                        if idle_deaths >= _MAX_IDLE_DEATHS:
                            raise R900Error(
                                f"evaluation workers keep dying before a rollout (exit code {p.exitcode})"
                            )
                    if pending:
                        spawn(slot)
        finally:
            bar.close()
            for p, conn in workers.values():
                try:
                    conn.send(None)
                except (BrokenPipeError, OSError):
                    pass
            for p, conn in workers.values():
                p.join(timeout=10)
                if p.is_alive():
                    p.terminate()
                conn.close()
        return [rollouts[i] for i in sorted(rollouts)], [crashes[i] for i in sorted(crashes)]


def summarise(
    task: str, metrics: dict[str, str], rollouts: list[dict], crashes: list[dict], **extra: Any
) -> dict:
    """Success rates (95 % Wilson intervals) over completed rollouts, plus the per-rollout records."""
    n = len(rollouts)
    rates = {name: (success_rate(sum(r[name] for r in rollouts), n) if n else None) for name in metrics}
    return {
        "task": task,
        "n_rollouts": n + len(crashes),
        "n_completed": n,
        "n_crashed": len(crashes),
        "metrics": rates,
        "rollouts": rollouts,
        "crashed": crashes,
        **extra,
    }
