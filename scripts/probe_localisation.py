"""Linear probe: how well do frozen encoder features localise the cubes? (a minutes-long screen).

Renders ``n`` reset frames of the stacking task from the default varied start distribution, encodes
them with each given encoder, and fits ridge regression from the features to the green and red cube
start (x, y); prints the held-out mean absolute error per axis in mm for two readouts:

- ``pooled``: the encoder's own vector (ViT class token, as the policy's default readout);
- ``gap``: the mean of the ViT's final-normed patch tokens (the other pooled vector, MAE's fine-tuning one);
- ``spatial``: fixed (untrained) spatial-softmax keypoints of every token channel, i.e. the softmax-
  weighted mean (x, y) position over the patch grid for each of the D channels (2 D numbers).

    python scripts/probe_localisation.py --encoders vit_tiny=none vit_tiny=runs/x/encoder.pt --size 128
    python scripts/probe_localisation.py --encoders vit_tiny=none --size 64 --camera bottom --task stack_two_layer
    python scripts/probe_localisation.py --encoders vit_tiny=none --size 64 --camera bottom --task stack_two_layer --relight 0.3
    python scripts/probe_localisation.py --encoders vit_tiny=none vit_tiny=none+sincos --size 64 --camera bottom --task stack_two_layer --attention-steps 3000

``--relight a`` multiplies each frame by its own brightness and colour gains in [1 - a, 1 + a]: how much a
readout's localisation depends on the light the frames were rendered under. ``--attention-steps N`` also
trains the policies' attention readout (one learned query over the tokens) with an MLP on the fitting
frames, a minute or so per 1,000 steps and encoder; ``none+sincos`` is a random-init ViT with the fixed
sin-cos position embedding of MAE and MoCo v3.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

import r900ssl.encoders  # noqa: F401  (import timm before the EGL context; see docs/policies.md)
from r900ssl.policies.readout import keypoints


def render_starts(n: int, size: int, task: str, seed: int, camera: str = "top") -> tuple[np.ndarray, np.ndarray]:
    import gymnasium as gym

    import r900ssl.sim  # noqa: F401

    env_id = {"stack_extended": "r900ssl/StackExtended-v0", "stack_two_layer": "r900ssl/StackTwoLayer-v0"}[task]
    env = gym.make(env_id, image_size=size, cameras=(camera,))
    frames, targets = [], []
    for i in range(n):
        obs, _ = env.reset(seed=seed + i)
        u = env.unwrapped
        frames.append(obs[f"{camera}_rgb"])
        targets.append(np.concatenate([u.object_pos("green_cube")[:2], u.object_pos("red_cube")[:2]]))
    env.close()
    return np.stack(frames), np.stack(targets) * 1000.0  # mm


@torch.no_grad()
def features(name: str, ckpt: str | None, frames: np.ndarray, size: int | None, grid: bool = False,
             pos_embed: str | None = None) -> dict[str, np.ndarray]:  # fmt: skip
    """``pooled``, and for a ViT ``gap`` and ``spatial`` (and with ``grid`` the patch tokens themselves)."""
    from r900ssl.encoders import build_encoder

    kwargs = {"image_size": size} if size else {}
    if pos_embed:
        kwargs["pos_embed"] = pos_embed
    enc = build_encoder(name, pretrained=ckpt, **kwargs).eval()
    out = {"pooled": [], "gap": [], "spatial": [], "grid": []}
    for i in range(0, len(frames), 32):
        x = enc.preprocess(torch.from_numpy(frames[i : i + 32]))
        out["pooled"].append(enc(x))
        if enc.is_vit:
            tok = enc.forward_tokens(x)[:, 1:]
            out["gap"].append(tok.mean(1))
            out["spatial"].append(keypoints(tok))
            if grid:
                out["grid"].append(tok)
    return {k: torch.cat(v).numpy() for k, v in out.items() if v}


def attention_error(grid: np.ndarray, y: np.ndarray, n_train: int, steps: int, seed: int = 0) -> float:
    """Held-out mean |error| (mm) of the policies' attention readout (``policy.readout=attention``: one
    learned query over the token grid, standardised per channel as ``feature_norm`` does) and a 256-unit
    MLP, trained with L1 on the first ``n_train`` frames (Adam 1e-3, batch 64)."""
    from torch import nn

    from r900ssl.policies.readout import AttentionPoolReadout

    g = torch.from_numpy(grid).float()
    g = (g - g[:n_train].mean((0, 1))) / (g[:n_train].std((0, 1)) + 1e-6)
    t = torch.from_numpy(y).float()
    mu, sd = t[:n_train].mean(0), t[:n_train].std(0)
    torch.manual_seed(seed)
    readout = AttentionPoolReadout(g.shape[-1])
    model = nn.Sequential(readout, nn.Linear(readout.out_dim, 256), nn.ReLU(), nn.Linear(256, t.shape[1]))
    opt = torch.optim.Adam(model.parameters(), 1e-3)
    for _ in range(steps):
        idx = torch.randint(0, n_train, (64,))
        loss = (model(g[idx]) - (t[idx] - mu) / sd).abs().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        return float((model(g[n_train:]) * sd + mu - t[n_train:]).abs().mean())


def ridge_error(x: np.ndarray, y: np.ndarray, n_train: int, alphas=(1e-3, 1e-2, 1e-1, 1, 10, 100)) -> float:
    """Held-out mean |error| (mm, over the 4 coordinates) of ridge regression, alpha chosen on a split."""
    mu, sd = x[:n_train].mean(0), x[:n_train].std(0) + 1e-6
    z = (x - mu) / sd
    z = np.concatenate([z, np.ones((len(z), 1))], 1)
    fit, sel = int(n_train * 0.8), slice(int(n_train * 0.8), n_train)

    def solve(a, rows):
        zz = z[rows]
        if zz.shape[1] > zz.shape[0]:  # more features than frames (raw pixels): the dual form, same weights
            return zz.T @ np.linalg.solve(zz @ zz.T + a * np.eye(len(zz)), y[rows])
        return np.linalg.solve(zz.T @ zz + a * np.eye(zz.shape[1]), zz.T @ y[rows])

    best = min(alphas, key=lambda a: np.abs(z[sel] @ solve(a, slice(0, fit)) - y[sel]).mean())
    w = solve(best, slice(0, n_train))
    return float(np.abs(z[n_train:] @ w - y[n_train:]).mean())


def relight(frames: np.ndarray, amplitude: float, seed: int = 0) -> np.ndarray:
    """The frames under another light each: every frame's pixels times one brightness factor and one
    factor per colour channel, each drawn uniformly from [1 - amplitude, 1 + amplitude] (clipped to 0-255).
    A screen for how much a readout depends on the light; amplitude 0 returns the frames unchanged."""
    if not 0.0 <= amplitude < 1.0:
        raise SystemExit(f"probe_localisation: --relight must be in [0, 1), got {amplitude}")
    if amplitude == 0.0:
        return frames
    rng = np.random.default_rng(seed)
    n = len(frames)
    gain = rng.uniform(1 - amplitude, 1 + amplitude, (n, 1, 1, 1)) * rng.uniform(1 - amplitude, 1 + amplitude, (n, 1, 1, 3))
    return np.clip(frames.astype(np.float32) * gain, 0, 255).astype(np.uint8)


def parser() -> argparse.ArgumentParser:
    """The command line (tests parse the commands in docs/ with it)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--encoders", nargs="+", required=True,
                    help="name=checkpoint|none|none+sincos [name=...] (none+sincos: random init, fixed sin-cos position embedding)")  # fmt: skip
    ap.add_argument("--size", type=int, default=128, help="render size (px)")
    ap.add_argument("--input", type=int, default=None, help="encoder input size (px); default: its own")
    ap.add_argument("--n", type=int, default=400)
    ap.add_argument("--train", type=int, default=300)
    ap.add_argument("--task", default="stack_extended", choices=("stack_extended", "stack_two_layer"))
    ap.add_argument("--seed", type=int, default=5000)
    ap.add_argument("--camera", default="top", choices=("top", "bottom"), help="the camera rendered")
    ap.add_argument("--relight", type=float, default=0.0,
                    help="per-frame brightness and colour gains in [1 - a, 1 + a] (0: the simulator's light)")  # fmt: skip
    ap.add_argument("--attention-steps", type=int, default=0,
                    help="also train the attention readout for this many steps per encoder (0: not run; ~1 min a 1,000)")  # fmt: skip
    return ap


def probe(args: argparse.Namespace) -> list[dict]:
    """The rows the probe prints: the guess, then every encoder's readouts, then raw pixels (<= 64 px)."""
    if args.attention_steps < 0:
        raise SystemExit(f"probe_localisation: --attention-steps must be >= 0, got {args.attention_steps}")
    if not 0 < args.train < args.n:
        raise SystemExit(f"probe_localisation: --train must be between 0 and --n ({args.n}), got {args.train}")
    frames, y = render_starts(args.n, args.size, args.task, args.seed, args.camera)
    frames = relight(frames, args.relight, args.seed)
    guess = float(np.abs(y[args.train :] - y[: args.train].mean(0)).mean())
    rows = [{"features": "mean start (guess)", "mm": round(guess, 1)}]
    for spec in args.encoders:
        name, sep, ckpt = spec.partition("=")
        if not sep:
            raise SystemExit(f"probe_localisation: an encoder is name=checkpoint or name=none, got {spec!r}")
        pos_embed = "sincos" if ckpt == "none+sincos" else None
        ckpt = None if ckpt in ("none", "", "none+sincos") else ckpt
        feats = features(name, ckpt, frames, args.input, grid=args.attention_steps > 0, pos_embed=pos_embed)
        label = f"{name} {ckpt or 'random' + ('+sincos' if pos_embed else '')}"
        grid = feats.pop("grid", None)
        if grid is not None:
            err = attention_error(grid, y, args.train, args.attention_steps)
            rows.append({"features": f"{label} attention", "mm": round(err, 1)})
        for readout, x in feats.items():
            rows.append({"features": f"{label} {readout}", "mm": round(ridge_error(x, y, args.train), 1)})
    if args.size <= 64:
        pix = frames.reshape(len(frames), -1).astype(np.float32)
        rows.append({"features": "raw pixels", "mm": round(ridge_error(pix, y, args.train), 1)})
    return rows


def main(argv: list[str] | None = None) -> None:
    args = parser().parse_args(argv)
    t0 = time.perf_counter()
    for r in probe(args):
        print(json.dumps(r))
    print(json.dumps({"wall_s": round(time.perf_counter() - t0, 1), "size": args.size, "input": args.input,
                      "relight": args.relight}))  # fmt: skip


if __name__ == "__main__":
    main()
