"""Simulator benchmark: control steps/s with cameras rendered, expert episodes per minute (one core).

    MUJOCO_GL=egl OMP_NUM_THREADS=1 python bench/bench_sim.py [--steps 300] [--episodes 10]

Target (issue 3): >= 100 control steps/s at 128 x 128 with both cameras. Numbers depend on the CPU
and on whatever else runs on it; run on an idle core for figures to publish.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from r900ssl.sim.actors import ScriptedExpert
from r900ssl.sim.envs import StackExtendedEnv, StackTwoLayerEnv


def control_steps_per_s(cameras, image_size: int, steps: int, offsamples: int = 4) -> float:
    env = StackTwoLayerEnv(image_size=image_size, cameras=cameras, offsamples=offsamples, max_steps=10**9)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    actions = rng.uniform(env.action_space.low, env.action_space.high, size=(steps, 5)).astype(np.float32)
    env.step(actions[0])  # first render creates the GL context: not timed
    t = time.perf_counter()
    for a in actions:
        env.step(a)
    rate = steps / (time.perf_counter() - t)
    env.close()
    return rate


def expert_episodes_per_min(
    env_cls, task: str, cameras, image_size: int, episodes: int
) -> tuple[float, float, float]:
    env = env_cls(image_size=image_size, cameras=cameras)
    ok, steps = 0, 0
    t = time.perf_counter()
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
    dt = time.perf_counter() - t
    env.close()
    return episodes / dt * 60, ok / episodes, steps / episodes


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
        rate = control_steps_per_s(cams, size, args.steps, ms)
        rows.append(
            (f"control steps/s, cameras={'+'.join(cams) or 'none'}, {size} px, MSAA {ms}", f"{rate:8.1f}")
        )
    for env_cls, task in [(StackTwoLayerEnv, "stack_two_layer"), (StackExtendedEnv, "stack_extended")]:
        for cams in [(), ("top", "bottom")]:
            epm, sr, st = expert_episodes_per_min(env_cls, task, cams, 128, args.episodes)
            rows.append(
                (
                    f"expert {task} episodes/min, cameras={'+'.join(cams) or 'none'} (success {sr:.0%}, {st:.0f} steps)",
                    f"{epm:8.1f}",
                )
            )
    w = max(len(r[0]) for r in rows)
    print(f"{'measurement':<{w}} | {'value':>8}")
    print("-" * (w + 11))
    for name, val in rows:
        print(f"{name:<{w}} | {val}")


if __name__ == "__main__":
    main()
