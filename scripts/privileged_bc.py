"""Privileged-state control: can the BC-GMM head grasp when it is *told* where the cubes are?

Trains the same mixture head BC-GMM uses (:class:`r900ssl.policies.bc_gmm.GMMHead`, the mixture NLL of
:mod:`r900ssl.policies.gmm`) on the simulator's true cube poses (both cubes' position and yaw as
``sin 4y, cos 4y``) plus the proprio, in place of an image feature, and rolls it out from the
environment's default (full, varied) start distribution. Nothing is rendered, so a row costs minutes.
If the head fails here, no encoder can help it; if it succeeds, the gap is the image's.

    python scripts/privileged_bc.py --demos 400 --steps 30000 --frame relative --rollouts 50

Prints one line per setting: grasps and stacks out of the rollouts, with Wilson intervals.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np
import torch

from r900ssl.eval.metrics import wilson_interval
from r900ssl.policies.bc_gmm import GMMHead
from r900ssl.policies.dataset import idle_steps, relative_actions
from r900ssl.policies.gmm import gmm_mode, gmm_nll, gmm_scales
from r900ssl.sim.actors import ScriptedExpert
from r900ssl.sim.envs import StackTwoLayerEnv

RELATIVE_DIMS = [0, 1, 2, 3]  # x, y, z, yaw: the dimensions the proprio shares with the action


def cube_state(env) -> np.ndarray:
    """Both cubes' (x, y, z) and yaw (mod 90 deg, as sin 4y, cos 4y): what a perfect encoder would give."""
    out = []
    for name in ("green_cube", "red_cube"):
        obj = env.state()["objects"][name]
        out += [*obj["pos"], math.sin(4 * obj["yaw"]), math.cos(4 * obj["yaw"])]
    return np.array(out, np.float32)


def demonstrations(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(state, proprio, action) of every non-idle step of ``n`` successful expert demonstrations."""
    states, props, acts = [], [], []
    for i in range(n):
        env = StackTwoLayerEnv(cameras=())
        obs, info = env.reset(seed=seed + i)
        expert = ScriptedExpert("stack_two_layer", rng=np.random.default_rng(seed + i))
        expert.reset(env)
        s, p, a = [], [], []
        for _ in range(env.max_steps):
            action = expert.act(obs, info)
            s.append(cube_state(env)), p.append(obs["proprio"].copy()), a.append(action)
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated or expert.done:
                break
        if not info["success"]:
            continue
        keep = ~idle_steps(np.array(p))
        states.append(np.array(s)[keep]), props.append(np.array(p)[keep]), acts.append(np.array(a)[keep])
    return np.concatenate(states), np.concatenate(props), np.concatenate(acts)


def _minmax(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = x.min(0), x.max(0)
    half = np.where(hi - lo > 1e-6, (hi - lo) / 2, 1.0)
    return lo + half, half


def train_head(states, props, acts, frame: str, means: str, steps: int, seed: int = 0):
    """The BC-GMM recipe of ``bc_gmm_tiny`` (MLP 256 x 2, 5 modes, Adam 1e-3, batch 64) on the states;
    returns ``act(state, proprio) -> action`` (mode of the mixture, env units)."""
    torch.manual_seed(seed)
    target = relative_actions(acts, props) if frame == "relative" else acts.copy()
    if frame == "relative":
        target[:, 4:] = acts[:, 4:]  # the gripper stays absolute, as BC-GMM's relative_dims default
    inputs = np.concatenate([states, props], 1)
    in_c, in_s = _minmax(inputs)
    out_c, out_s = _minmax(target)
    x = torch.tensor((inputs - in_c) / in_s, dtype=torch.float32)
    y = torch.tensor((target - out_c) / out_s, dtype=torch.float32)
    head = GMMHead(x.shape[1], [256, 256], 5)
    opt = torch.optim.Adam(head.parameters(), 1e-3)
    gen = torch.Generator().manual_seed(seed)
    squash = torch.tanh if means == "tanh" else (lambda m: m)
    for _ in range(steps):
        idx = torch.randint(0, len(x), (64,), generator=gen)
        mu, raw, logits = head(x[idx])
        loss = gmm_nll(squash(mu), gmm_scales(raw), logits, y[idx]).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    head.eval()

    def act(state: np.ndarray, proprio: np.ndarray) -> np.ndarray:
        z = torch.tensor(((np.concatenate([state, proprio]) - in_c) / in_s)[None], dtype=torch.float32)
        with torch.no_grad():
            mu, _, logits = head(z)
            a = gmm_mode(squash(mu), logits)[0].numpy() * out_s + out_c
        if frame == "relative":
            a[RELATIVE_DIMS] += proprio[RELATIVE_DIMS]
        return a.astype(np.float32)

    return act


def roll_out(act, n: int, seed: int) -> dict[str, int]:
    grasps = stacks = 0
    for i in range(n):
        env = StackTwoLayerEnv(cameras=())
        obs, info = env.reset(seed=seed + i)
        for _ in range(env.max_steps):
            obs, _, terminated, truncated, info = env.step(act(cube_state(env), obs["proprio"]))
            if terminated or truncated:
                break
        grasps += bool(info["grasped"])
        stacks += bool(info["stacked"])
    return {"grasp": grasps, "stack": stacks, "rollouts": n}


def parser() -> argparse.ArgumentParser:
    """The command line (tests parse the commands in docs/ with it)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--demos", type=int, default=100, help="successful expert demonstrations (seeds 0..)")
    ap.add_argument("--steps", type=int, default=15000, help="BC iterations")
    ap.add_argument("--frame", nargs="+", default=["absolute", "relative"], choices=["absolute", "relative"])
    ap.add_argument("--means", nargs="+", default=["none"], choices=["none", "tanh"])
    ap.add_argument("--rollouts", type=int, default=50, help="rollouts from the default varied starts")
    ap.add_argument("--seed", type=int, default=100000, help="first rollout seed")
    ap.add_argument("--json", default=None, help="also write the rows to this file")
    return ap


def main(argv: list[str] | None = None) -> list[dict]:
    args = parser().parse_args(argv)
    t0 = time.perf_counter()
    data = demonstrations(args.demos, 0)
    print(f"{args.demos} demonstrations, {len(data[0])} steps ({time.perf_counter() - t0:.0f} s)", flush=True)
    rows = []
    for frame in args.frame:
        for means in args.means:
            t0 = time.perf_counter()
            result = roll_out(train_head(*data, frame, means, args.steps), args.rollouts, args.seed)
            row = {"demos": args.demos, "steps": args.steps, "frame": frame, "means": means, **result,
                   "seconds": round(time.perf_counter() - t0, 1)}
            rows.append(row)
            cells = []
            for k in ("grasp", "stack"):
                lo, hi = wilson_interval(result[k], args.rollouts)
                cells.append(f"{k} {result[k]}/{args.rollouts} [{lo:.2f}, {hi:.2f}]")
            print(f"frame={frame} means={means}: " + ", ".join(cells) + f" ({row['seconds']} s)", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    return rows


if __name__ == "__main__":
    main()
