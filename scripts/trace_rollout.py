"""Trace one simulator rollout of a trained policy, step by step (a diagnostic for a failing policy).

Prints, every ``--every`` steps, the hand's position and gripper opening, the move the policy commands
from there (its target minus the current pose, mm), the gripper command, both cubes' positions and the
simulator's grasped / stacked flags. It shows where in a task a policy goes wrong, which a success rate
cannot: docs/findings.md ("DART") traces a policy that carries the cube and then stalls.

    python scripts/trace_rollout.py --policy runs/cpu_dart/steps/policy_untrained_vit_tiny_spatial_bc_gmm_seed0/train/policy.pt --seed 1995565018
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

import r900ssl.encoders  # noqa: F401  (import timm before the EGL context; see docs/policies.md)


def _mm(v) -> list[float]:
    return [round(float(x) * 1000, 1) for x in v]


def trace(policy_path: str, task: str, seed: int, every: int, max_steps: int | None) -> list[dict]:
    from r900ssl.policies.base import load_policy
    from r900ssl.sim import make_env

    policy = load_policy(policy_path).eval()
    meta = policy.checkpoint_meta
    camera = meta.get("camera", "top")
    size = int(meta.get("data_image_size") or 64)
    env = make_env(task, image_size=size, cameras=(camera,), max_steps=max_steps)
    obs, info = env.reset(seed=seed)
    policy.reset(seed=seed)
    sim = env.unwrapped
    rows = []
    for t in range(sim.max_steps):
        image = obs[f"{camera}_rgb"][None]
        proprio = np.asarray(obs["proprio"], np.float32)[None]
        action = np.asarray(policy.predict_action({"top_rgb": image, "proprio": proprio}), np.float32).reshape(-1, 5)[0]
        if t % every == 0:
            p = obs["proprio"]
            rows.append({
                "step": t,
                "hand_mm": _mm(p[:3]),
                "gripper": round(float(p[4]), 2),
                "move_mm": _mm(action[:3] - p[:3]),
                "gripper_cmd": round(float(action[4]), 2),
                "green_mm": _mm(sim.object_pos("green_cube")),
                "red_mm": _mm(sim.object_pos("red_cube")),
                "grasped": bool(info.get("grasped", False)),
                "stacked": bool(info.get("stacked", False)),
            })  # fmt: skip
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    env.close()
    rows.append({"end_step": t + 1, "grasped": bool(info.get("grasped")), "stacked": bool(info.get("stacked"))})
    return rows


def parser() -> argparse.ArgumentParser:
    """The command line (tests parse the commands in docs/ with it)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--policy", required=True, help="a policy.pt written by python -m r900ssl.train_policy")
    ap.add_argument("--task", default="stack_two_layer", choices=("stack_two_layer", "stack_extended"))
    ap.add_argument("--seed", type=int, default=0, help="the simulator seed: it draws the cube starts")
    ap.add_argument("--every", type=int, default=5, help="print every N-th step")
    ap.add_argument("--max-steps", type=int, default=None, help="control steps (default: the task's)")
    return ap


def main(argv: list[str] | None = None) -> None:
    args = parser().parse_args(argv)
    if args.every < 1:
        raise SystemExit(f"trace_rollout: --every must be >= 1, got {args.every}")
    torch.set_num_threads(1)
    for row in trace(args.policy, args.task, args.seed, args.every, args.max_steps):
        print(json.dumps(row))


if __name__ == "__main__":
    main()
