"""Simulator benchmark: control steps/s with cameras rendered, expert episodes per minute (one core).

    MUJOCO_GL=egl OMP_NUM_THREADS=1 python bench/bench_sim.py [--steps 300] [--episodes 10]
        [--rates 3000]      # also measure the random actors' success rates on that many seeds
        [--detector 200]    # also measure detector / simulator label agreement on that many episodes

Target: >= 100 control steps/s at 128 x 128 with both cameras. Each figure is given per
wall-clock second and per CPU second of this process (all its threads; llvmpipe is limited to one
render thread): on a busy machine the wall figure drops, the CPU figure is what one free core does.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("LP_NUM_THREADS", "1")  # one llvmpipe render thread: the figures are for one core

import numpy as np

from r900ssl.sim.actors import RandomGraspActor, RandomStackActor, ScriptedExpert
from r900ssl.sim.detect import SuccessDetector
from r900ssl.sim.envs import StackExtendedEnv, StackTwoLayerEnv


def control_steps_per_s(cameras, image_size: int, steps: int, offsamples: int = 4) -> tuple[float, float]:
    env = StackTwoLayerEnv(image_size=image_size, cameras=cameras, offsamples=offsamples, max_steps=10**9)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    actions = rng.uniform(env.action_space.low, env.action_space.high, size=(steps, 5)).astype(np.float32)
    env.step(actions[0])  # first render creates the GL context: not timed
    t, c = time.perf_counter(), time.process_time()
    for a in actions:
        env.step(a)
    rate = steps / (time.perf_counter() - t), steps / (time.process_time() - c)
    env.close()
    return rate


def expert_episodes_per_min(
    env_cls, task: str, cameras, image_size: int, episodes: int
) -> tuple[float, float, float]:
    env = env_cls(image_size=image_size, cameras=cameras)
    ok, steps = 0, 0
    env.reset(seed=0)
    env.render_camera("top")  # first render creates the GL context: not timed
    t, c = time.perf_counter(), time.process_time()
    for seed in range(episodes):
        obs, info = env.reset(seed=seed)
        expert = ScriptedExpert(task, rng=np.random.default_rng(seed))
        expert.reset(env)
        for _ in range(env.max_steps):
            obs, _, term, trunc, info = env.step(expert.act(obs, info))
            steps += 1
            if term or trunc:
                break
        ok += info["success"]
    dt, dc = time.perf_counter() - t, time.process_time() - c
    env.close()
    return (episodes / dt * 60, episodes / dc * 60), ok / episodes, steps / episodes


def _play(env, actor, seed, detector=None):
    obs, info = env.reset(seed=seed)
    actor.reset(env)
    if detector is not None:
        detector.update(obs["bottom_rgb"], obs["top_rgb"], obs["proprio"])
    for _ in range(env.max_steps):
        obs, _, term, trunc, info = env.step(actor.act(obs, info))
        if detector is not None:
            detector.update(obs["bottom_rgb"], obs["top_rgb"], obs["proprio"])
        if term or trunc or actor.done:
            break
    return info


def random_rates(n: int) -> list[tuple[str, int, int]]:
    """Successes of the default random actors on seeds 0..n-1 (actor stream [seed, 1], never the env's)."""
    out = []
    for subtask, make in (("grasp", RandomGraspActor), ("stack", RandomStackActor)):
        env = StackTwoLayerEnv(cameras=(), subtask=subtask)
        wins = sum(bool(_play(env, make(rng=np.random.default_rng([s, 1])), s)["success"]) for s in range(n))
        out.append((f"random {subtask} (default settings)", wins, n))
    return out


def detector_agreement(n: int, image_size: int = 128, first: int = 0) -> dict:
    """Episode-label agreement of the camera detector with the simulator, and start-position error."""
    kw = {"image_size": image_size, "terminate_on_success": False}
    envs = {
        "expert": StackTwoLayerEnv(**kw),
        "extended": StackExtendedEnv(**kw),
        "grasp": StackTwoLayerEnv(subtask="grasp", **kw),
        "stack": StackTwoLayerEnv(subtask="stack", **kw),
    }
    agree, errors, disagree = [], [], []
    for seed in range(first, first + n):
        kind = list(envs)[seed % 4]
        env, rng = envs[kind], np.random.default_rng([seed, 1])
        if kind == "expert":
            actor = ScriptedExpert("stack_two_layer", rng=rng, noise=0.002)
        elif kind == "extended":
            actor = ScriptedExpert("stack_extended", rng=rng)
        elif kind == "grasp":  # a narrower pick-up square / drop-off disc: successes and failures both occur
            actor = RandomGraspActor(rng=rng, sample_half=0.03)
        else:
            actor = RandomStackActor(rng=rng, radius=0.01)
        det = SuccessDetector(env.task, env.subtask, image_size=image_size, max_gap=env.cell.gripper_max_gap)
        info = _play(env, actor, seed, det)
        label = det.label()
        agree.append([label[k] == info[k] for k in ("grasped", "placed", "stacked", "success")])
        if not all(agree[-1]):
            disagree.append(
                f"seed {seed} ({kind}): "
                + ", ".join(
                    f"{k} camera {label[k]} sim {info[k]}"
                    for k in ("grasped", "placed", "stacked")
                    if label[k] != info[k]
                )
            )
        for c in ("green", "red"):
            est = label[f"{c}_start"]
            errors.append(np.inf if est is None else float(np.abs(est[:2] - info[f"{c}_start"][:2]).max()))
    a, e = np.array(agree), np.array(errors)
    return {
        "episodes": n,
        "per_flag": a.mean(0),
        "all": a.all(1).mean(),
        "err_mm": (e.mean() * 1e3, np.percentile(e, 95) * 1e3, e.max() * 1e3),
        "disagree": disagree,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=300, help="control steps per rendering measurement")
    p.add_argument("--episodes", type=int, default=10, help="expert episodes per measurement")
    p.add_argument(
        "--rates", type=int, default=0, help="seeds for the random actors' success rates (0: skip)"
    )
    p.add_argument("--detector", type=int, default=0, help="episodes for detector agreement (0: skip)")
    p.add_argument("--detector-first", type=int, default=0, help="first seed of the detector episodes")
    args = p.parse_args()
    rows = []
    for cams, size, ms in [
        ((), 128, 4),
        (("top",), 128, 4),
        (("top", "bottom"), 128, 4),
        (("top", "bottom"), 128, 0),
        (("top", "bottom"), 96, 4),
        (("top", "bottom"), 224, 4),
    ]:
        wall, cpu = control_steps_per_s(cams, size, args.steps, ms)
        rows.append((f"control steps/s, cameras={'+'.join(cams) or 'none'}, {size} px, MSAA {ms}", wall, cpu))
    for env_cls, task in [(StackTwoLayerEnv, "stack_two_layer"), (StackExtendedEnv, "stack_extended")]:
        for cams in [(), ("top", "bottom")]:
            (wall, cpu), sr, st = expert_episodes_per_min(env_cls, task, cams, 128, args.episodes)
            name = f"expert {task} episodes/min, cameras={'+'.join(cams) or 'none'} (success {sr:.0%}, {st:.0f} steps)"
            rows.append((name, wall, cpu))
    w = max(len(r[0]) for r in rows)
    print(f"{'measurement':<{w}} | {'per wall s':>10} | {'per CPU s':>10}")
    print("-" * (w + 27))
    for name, wall, cpu in rows:
        print(f"{name:<{w}} | {wall:10.1f} | {cpu:10.1f}")
    if args.rates:
        print()
        for name, wins, n in random_rates(args.rates):
            print(f"{name}: {wins} / {n} = {wins / n:.2%}")
    if args.detector:
        r = detector_agreement(args.detector, first=args.detector_first)
        g, pl, st, su = r["per_flag"]
        print(
            f"\ndetector: {r['all']:.1%} of {r['episodes']} episodes agree on every label "
            f"(grasped {g:.1%}, placed {pl:.1%}, stacked {st:.1%}, success {su:.1%}); start error mm "
            "mean {:.2f} / p95 {:.2f} / max {:.2f}".format(*r["err_mm"])
        )
        for line in r["disagree"]:
            print(f"  disagreement: {line}")


if __name__ == "__main__":
    main()
