"""Dataset generators behind ``python -m r900ssl.generate task=<task> actor=<actor> episodes=N out=DIR``.

- Stacking tasks (``task=stack_two_layer`` / ``stack_extended``) write episode files in the foundation
  format (:mod:`r900ssl.data.episodes`), ``chunk`` episodes per file ``episodes-<first>.hdf5``. The
  ``actor`` is ``expert`` (demonstrations, Sec. IV-C's 200 human demos), ``random_grasp`` (subtask i,
  stage S1) or ``random_stack`` (subtask ii, stage S4). Each episode's ``success`` is the camera
  detector's label (as the paper's pipeline labels); the simulator's ground truth is ``success_sim``.
- ``task=push`` writes the random planar-pushing video (Sec. III-B) straight into frame shards
  (:class:`r900ssl.data.shards.ShardWriter`) plus ``index.json``.

Episode ``k`` uses seed ``seed + k`` whatever ``workers`` is, so the output does not depend on it.
Every chunk is written atomically; a rerun skips chunks that are complete.
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from r900ssl.errors import ConfigError

ACTORS = {
    "stack_two_layer": ("expert", "random_grasp", "random_stack"),
    "stack_extended": ("expert",),
    "push": ("pusher",),
}
SUBTASK_OF_ACTOR = {"expert": "full", "random_grasp": "grasp", "random_stack": "stack", "pusher": "full"}
DONE_DIR = ".done"  # push: one marker per finished chunk, holding its shard infos


def grasp_only(cfg: dict) -> bool:
    """Whether the expert stops once it holds the green cube (``expert.stop_after_grasp``)."""
    return cfg["actor"] == "expert" and bool((cfg.get("expert") or {}).get("stop_after_grasp"))


def subtask_of(cfg: dict) -> str:
    """The two-layer subtask an episode is judged on: the actor's, or ``grasp`` for grasp-only demonstrations."""
    return "grasp" if grasp_only(cfg) else SUBTASK_OF_ACTOR[cfg["actor"]]


@dataclass(frozen=True)
class Job:
    """One chunk of episodes ``first .. first + count - 1``, everything a worker needs to make it."""

    chunk: int
    first: int
    count: int
    cfg: dict


def _chunk_path(out: Path, first: int) -> Path:
    return out / f"episodes-{first:06d}.hdf5"


def check_config(cfg: dict) -> None:
    """Fail early, with one line, on a bad task/actor/count."""
    task = cfg["task"]["name"]
    if task not in ACTORS:
        raise ConfigError(f"unknown task {task!r}; choices: {', '.join(sorted(ACTORS))}")
    if cfg["actor"] not in ACTORS[task]:
        raise ConfigError(
            f"actor {cfg['actor']!r} does not fit task {task!r}; choices: {', '.join(ACTORS[task])}"
        )
    for key in ("episodes", "workers", "chunk"):
        v = cfg[key]
        if isinstance(v, bool) or not isinstance(v, int) or v < (0 if key == "episodes" else 1):
            raise ConfigError(
                f"{key}={v!r}; expected a {'non-negative' if key == 'episodes' else 'positive'} integer"
            )
    if not cfg.get("out"):
        raise ConfigError("out is empty; pass out=<directory>")
    if grasp_only(cfg) and task != "stack_two_layer":
        raise ConfigError(
            f"expert.stop_after_grasp=true judges episodes on stack_two_layer's grasp subtask; task {task!r} "
            "has none (choices: task=stack_two_layer, or expert.stop_after_grasp=false)"
        )


def make_actor(cfg: dict, rng: np.random.Generator):
    from r900ssl.sim import actors

    name = cfg["actor"]
    if name == "expert":
        return actors.ScriptedExpert(cfg["task"]["name"], rng=rng, **cfg["expert"])
    if name == "random_grasp":
        return actors.RandomGraspActor(rng=rng, **cfg["random_grasp"])
    if name == "random_stack":
        kw = dict(cfg["random_stack"])
        kw["z_range"] = tuple(kw.pop("z_range"))
        return actors.RandomStackActor(rng=rng, **kw)
    return actors.RandomPusher(rng=rng, **cfg["pusher"])


def make_env(cfg: dict):
    from r900ssl.sim import make_env as build

    task = cfg["task"]["name"]
    kw: dict[str, Any] = {
        "image_size": int(cfg["image_size"]),
        "cameras": tuple(cfg["cameras"]),
        "max_steps": cfg.get("max_steps"),
        "terminate_on_success": False,  # record until the actor has finished: the detector judges then
        "gripper_max_gap": cfg["task"].get("gripper_max_gap"),
    }
    if task == "stack_two_layer":
        kw["subtask"] = subtask_of(cfg)
    if task == "push":
        kw["objects"] = [tuple(o) for o in cfg["task"]["objects"]]
        kw["max_steps"] = int(cfg["task"]["steps_per_episode"])
    return build(task, **kw)


def run_episode(env, cfg: dict, seed: int) -> dict[str, Any]:
    """Play one episode; return its arrays, the simulator's flags and the detector's label."""
    from r900ssl.sim.detect import SuccessDetector

    rng = np.random.default_rng([seed, 1])  # actor noise independent of the env's own stream
    obs, info = env.reset(seed=seed)
    actor = make_actor(cfg, rng)
    actor.reset(env)
    detector = None
    if cfg["task"]["name"] != "push" and "bottom" in env.cameras:
        detector = SuccessDetector(
            env.task, env.subtask, image_size=env.image_size, max_gap=env.cell.gripper_max_gap
        )
        detector.update(obs["bottom_rgb"], obs.get("top_rgb"), obs["proprio"])
    frames: dict[str, list] = {f"{c}_rgb": [] for c in env.cameras}
    proprio, actions, flags = [], [], []
    success_step = None
    sim_flags = ("grasped", "placed", "stacked")
    for _ in range(env.max_steps):
        for key, stored in frames.items():
            stored.append(obs[key])
        proprio.append(obs["proprio"])
        action = actor.act(obs, info)
        actions.append(action)  # the actor's own command is the label, also when the arm is disturbed
        obs, _, terminated, truncated, info = env.step(actor.execute(action))
        if success_step is None and info.get("success"):
            success_step = len(actions) - 1  # the step whose action completed the task
        if detector is not None:
            det = detector.update(obs["bottom_rgb"], obs.get("top_rgb"), obs["proprio"])
            flags.append([det[k] for k in sim_flags])
        if terminated or truncated or actor.done:
            break
    out = {
        "frames": {k: np.stack(v) for k, v in frames.items()},
        "proprio": np.stack(proprio).astype(np.float32),
        "actions": np.stack(actions).astype(np.float32),
        "info": info,
        "label": detector.label() if detector is not None else None,
        "flags": np.array(flags, dtype=np.uint8) if flags else None,
        "actor_target": None if getattr(actor, "target", None) is None else np.asarray(actor.target).tolist(),
        "success_step": success_step,
    }
    return out


def _episode_record(ep: dict, cfg: dict, seed: int, index: int):
    from r900ssl.data.episodes import Episode

    info, label = ep["info"], ep["label"]
    sim = {k: bool(info[k]) for k in ("grasped", "placed", "stacked", "success")}
    sim_starts = {k: np.asarray(info[k], dtype=float).tolist() for k in ("green_start", "red_start")}
    attrs: dict[str, Any] = {
        "task": cfg["task"]["name"],
        "subtask": subtask_of(cfg),
        "stage": str(cfg["stage_label"]),
        "seed": int(seed),
        "success_sim": sim["success"],
    }
    if ep.get("success_step") is not None:
        # The episode goes on after the task is done (release, retreat, rest) so that the camera detector
        # can judge; a policy evaluated until success can train up to this step only (data.until_success).
        attrs["success_step"] = int(ep["success_step"])
    meta: dict[str, Any] = {
        "actor": cfg["actor"],
        "sim": {**sim, **sim_starts},
        "actor_target": ep["actor_target"],
    }
    if label is not None:
        attrs["success"] = bool(label["success"])
        for k in ("green_start", "red_start"):
            # A start the bottom camera could not see falls back to the simulator's (recorded in meta).
            measured = label[k]
            attrs[k] = np.asarray(sim_starts[k] if measured is None else measured, dtype=float)
        meta["detector"] = {k: bool(label[k]) for k in ("grasped", "placed", "stacked", "success")}
        meta["start_source"] = {
            k: ("sim" if label[k] is None else "bottom_camera") for k in ("green_start", "red_start")
        }
    else:  # no bottom camera recorded: no pipeline label exists, say so and use the simulator's
        attrs["success"] = sim["success"]
        attrs["green_start"] = np.asarray(sim_starts["green_start"])
        attrs["red_start"] = np.asarray(sim_starts["red_start"])
        meta["label_source"] = "sim"
    attrs["meta"] = meta
    frames = ep["frames"]
    if "top_rgb" not in frames:
        raise ConfigError("cameras must include top: episode files always hold the top camera")
    return Episode(
        name=f"ep_{index:06d}",
        top_rgb=frames["top_rgb"],
        bottom_rgb=frames.get("bottom_rgb"),
        proprio=ep["proprio"],
        actions=ep["actions"],
        flags=ep["flags"],
        attrs=attrs,
    )


def _run_stack_chunk(job: Job) -> dict:
    from r900ssl.data.episodes import EpisodeWriter

    cfg, out = job.cfg, Path(job.cfg["out"])
    path = _chunk_path(out, job.first)
    if path.exists():
        return {"chunk": job.chunk, "skipped": True, "episodes": job.count, "success": None}
    env = make_env(cfg)
    n_ok = n_sim = 0
    try:
        with EpisodeWriter(path) as writer:
            for k in range(job.first, job.first + job.count):
                seed = int(cfg["seed"]) + k
                ep = _episode_record(run_episode(env, cfg, seed), cfg, seed, k)
                n_ok += ep.attrs["success"]
                n_sim += ep.attrs["success_sim"]
                writer.write(ep)
    finally:
        env.close()
    return {
        "chunk": job.chunk,
        "skipped": False,
        "episodes": job.count,
        "success": n_ok,
        "success_sim": n_sim,
    }


def _push_shards_per_chunk(cfg: dict) -> int:
    frames = int(cfg["chunk"]) * int(cfg["task"]["steps_per_episode"]) * len(cfg["task"]["shard_cameras"])
    return math.ceil(frames / int(cfg["task"]["frames_per_shard"]))


def _run_push_chunk(job: Job) -> dict:
    from r900ssl.data.shards import ShardWriter, shard_name
    from r900ssl.io import atomic_write_json

    cfg, out = job.cfg, Path(job.cfg["out"])
    marker = out / DONE_DIR / f"chunk-{job.chunk:06d}.json"
    if marker.exists():
        return {
            "chunk": job.chunk,
            "skipped": True,
            "episodes": job.count,
            "shards": json.loads(marker.read_text()),
        }
    per = _push_shards_per_chunk(cfg)
    start = job.chunk * per
    for i in range(start, start + per):  # shards of an interrupted run of this chunk: remade identically
        (out / shard_name(i)).unlink(missing_ok=True)
    env = make_env(cfg)
    t = cfg["task"]
    try:
        with ShardWriter(
            out, int(t["frames_per_shard"]), int(t["jpeg_quality"]), start_shard=start
        ) as writer:
            for k in range(job.first, job.first + job.count):
                seed = int(cfg["seed"]) + k
                ep = run_episode(env, cfg, seed)
                for cam in t["shard_cameras"]:
                    for i, rgb in enumerate(ep["frames"][f"{cam}_rgb"]):
                        meta = {
                            "source": "sim_push",
                            "episode": f"push_{k:06d}",
                            "frame": i,
                            "timestamp": i / 10.0,
                            "camera": cam,
                        }
                        writer.add(rgb, meta)
        shards = [s.__dict__ for s in writer.shards]
    finally:
        env.close()
    marker.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(marker, shards)
    return {"chunk": job.chunk, "skipped": False, "episodes": job.count, "shards": shards}


def _run_job(job: Job) -> dict:
    os.environ.setdefault("MUJOCO_GL", "egl")
    if job.cfg["task"]["name"] == "push":
        return _run_push_chunk(job)
    return _run_stack_chunk(job)


#: Settings that do not change what a chunk holds: a rerun may change them (more episodes extend the set).
FREE_SETTINGS = ("out", "workers", "progress", "episodes")
SETTINGS_FILE = "settings.json"
# Expert settings added after folders were made: a folder whose settings lack them was made with these.
EXPERT_SETTINGS_BEFORE = {
    "grasp_yaw": "align", "hold_gap": 0.018, "pace": [0.75, 1.15], "stop_after_grasp": False,
    "execution_noise": 0.0, "execution_corr": 0.9,
}  # fmt: skip


def check_settings(out: Path, cfg: dict) -> None:
    """Record the settings in ``out/settings.json``; refuse a folder made with other settings (its chunks
    would be skipped as complete and the old data kept)."""
    from r900ssl.cli import config_changes
    from r900ssl.io import atomic_write_json, to_plain

    settings = to_plain({k: v for k, v in cfg.items() if k not in FREE_SETTINGS})
    path = out / SETTINGS_FILE
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            old = None
        if isinstance(old, dict):
            if isinstance(old.get("expert"), dict):
                old["expert"] = {**EXPERT_SETTINGS_BEFORE, **old["expert"]}
            changed = config_changes(old, settings, may_change=())
            if changed:
                raise ConfigError(
                    f"out={str(out)!r} was made with other settings ({'; '.join(changed[:3])}); "
                    "use a new out= folder"
                )
            return
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(path, settings)


def generate(cfg: dict) -> dict:
    """Make every chunk that is missing; return a summary (chunks made and skipped, success counts)."""
    check_config(cfg)
    out = Path(cfg["out"])
    check_settings(out, cfg)
    from r900ssl.cli import record_hydra_files

    record_hydra_files()  # Hydra's .hydra/ record (under hydra.run.dir), once the settings are known to fit
    n, size = int(cfg["episodes"]), int(cfg["chunk"])
    jobs = [Job(c, c * size, min(size, n - c * size), cfg) for c in range(math.ceil(n / size))]
    results = []
    bar = tqdm(
        total=n,
        desc=f"{cfg['task']['name']}/{cfg['actor']}",
        unit="ep",
        disable=cfg.get("progress") is False or None,
    )
    workers = min(int(cfg["workers"]), max(1, len(jobs)))
    try:
        if workers == 1:
            for job in jobs:
                results.append(_run_job(job))
                bar.update(job.count)
        else:
            # spawn: each worker opens its own OpenGL context; forked contexts are not safe. One llvmpipe
            # render thread per worker: N single-threaded processes beat one multi-threaded renderer.
            os.environ.setdefault("LP_NUM_THREADS", "1")
            with mp.get_context("spawn").Pool(workers) as pool:
                for res in pool.imap_unordered(_run_job, jobs):
                    results.append(res)
                    bar.update(res["episodes"])
    finally:
        bar.close()
    summary = {
        "task": cfg["task"]["name"],
        "actor": cfg["actor"],
        "episodes": n,
        "chunks_made": sum(not r["skipped"] for r in results),
        "chunks_skipped": sum(r["skipped"] for r in results),
        "out": str(out),
    }
    made = [r for r in results if not r["skipped"]]
    if cfg["task"]["name"] == "push":
        from r900ssl.data.shards import ShardInfo, write_index

        shards = [ShardInfo(**s) for r in results for s in r["shards"]]
        write_index(out, shards, config={k: v for k, v in cfg.items() if k != "out"})
        summary["frames"] = sum(s.frames for s in shards)
    elif made:
        summary["success_made"] = sum(r["success"] for r in made)
        summary["success_sim_made"] = sum(r["success_sim"] for r in made)
        summary["episodes_made"] = sum(r["episodes"] for r in made)
    return summary


if __name__ == "__main__":  # ``python -m r900ssl.sim.generate``: an alias of ``python -m r900ssl.generate``
    from r900ssl.generate import main

    main()
