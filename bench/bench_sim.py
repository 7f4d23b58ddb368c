"""Simulator benchmark: control steps/s with cameras rendered, expert episodes per minute (one core).

    MUJOCO_GL=egl OMP_NUM_THREADS=1 python bench/bench_sim.py [--steps 300] [--episodes 10]

Target (issue 3): >= 100 control steps/s at 128 x 128 with both cameras. Each figure is given per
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

from r900ssl.sim.actors import ScriptedExpert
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


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=300, help="control steps per rendering measurement")
    p.add_argument("--episodes", type=int, default=10, help="expert episodes per measurement")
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


if __name__ == "__main__":
    main()
