"""Policy benchmarks: BC-GMM iterations/s on cached features, feature caching, rollouts per minute,
and (from bench/_diffusion.py) Diffusion Policy training steps/s and per-chunk latency. One table.

    MUJOCO_GL=egl OMP_NUM_THREADS=1 python bench/bench_policy.py [--bc-steps 300] [--rollouts 4]
        [--skip-diffusion] [--device cpu|cuda]

BC-GMM runs through the one Trainer (``r900ssl.engine.trainer``) exactly as ``train_policy`` does on
cached features (``RandomBatches`` over stacked windows), so the figure includes the optimiser step
and logging. Rollouts are full episodes of ``stack_two_layer`` (64 px top camera) with a BC-GMM tiny
policy: simulator + rendering + encoder + head at every 10 Hz step.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import torch

import r900ssl.encoders  # noqa: F401 - timm/torchvision (triton) load before any MuJoCo EGL context
from r900ssl.policies import build_policy


def _demo_set(n_episodes: int, n_steps: int, feature_dim: int, seed: int = 0):
    from r900ssl.policies.dataset import DemoDataset, DemoEpisode

    rng = np.random.default_rng(seed)
    eps = [
        DemoEpisode(
            path="mem",
            name=f"e{i}",
            proprio=rng.random((n_steps, 5), dtype=np.float32),
            actions=rng.random((n_steps, 5), dtype=np.float32),
        )
        for i in range(n_episodes)
    ]
    ds = DemoDataset(eps)
    ds.attach_features([torch.randn(n_steps, feature_dim) for _ in range(n_episodes)])
    return ds


def bc_iterations_per_s(encoder: str, hidden: list[int], batch: int, steps: int, device: str) -> float:
    """Trainer steps/s of BC-GMM on cached features (synthetic features, 200 episodes x 50 steps)."""
    from r900ssl.engine.trainer import Trainer, TrainerConfig
    from r900ssl.policies.dataset import RandomBatches

    policy = build_policy("bc_gmm", encoder={"name": encoder}, hidden_dims=hidden)
    ds = _demo_set(200, 50, policy.feature_dim)
    policy.set_normalizer(ds.get_normalizer())
    cfg = TrainerConfig(
        max_steps=steps,
        batch_size=batch,
        optimizer="adam",
        lr=1e-4,
        weight_decay=1e-4,
        schedule="constant",
        ckpt_every=10**9,
        log_every=max(1, steps // 2),
        progress=False,
        device=device,
        resume=False,
    )
    with tempfile.TemporaryDirectory() as tmp:
        warm = TrainerConfig(**{**cfg.to_dict(), "max_steps": 10, "betas": tuple(cfg.betas)})
        Trainer(policy, warm, Path(tmp) / "warm", RandomBatches(ds, batch)).fit()
        t0 = time.perf_counter()
        Trainer(policy, cfg, Path(tmp) / "run", RandomBatches(ds, batch)).fit()
        return steps / (time.perf_counter() - t0)


def caching_frames_per_s(encoder: str, frames: int, size: int) -> float:
    from r900ssl.policies.dataset import DemoDataset, DemoEpisode
    from r900ssl.policies.features import compute_features
    from r900ssl.policies.frozen import PolicyEncoder

    enc = PolicyEncoder({"name": encoder})
    rng = np.random.default_rng(0)
    ep = DemoEpisode(
        path="mem",
        name="e",
        proprio=np.zeros((frames, 5), np.float32),
        actions=np.zeros((frames, 5), np.float32),
        frames=rng.integers(0, 255, (frames, size, size, 3), dtype=np.uint8),
    )
    ds = DemoDataset([ep])
    t0 = time.perf_counter()
    compute_features(enc, ds)
    return frames / (time.perf_counter() - t0)


def rollouts_per_minute(n: int, workers: int) -> tuple[float, float]:
    """(episodes/min, mean steps/episode) of full stack_two_layer rollouts with a BC-GMM tiny policy."""
    from r900ssl.eval.runner import SimRunner

    policy = build_policy(
        "bc_gmm", encoder={"name": "resnet_tiny"}, hidden_dims=[256, 256], eval_sampling="mode"
    )
    runner = SimRunner("stack_two_layer", n_rollouts=n, seed=0, workers=workers, image_size=64)
    t0 = time.perf_counter()
    out = runner.run(policy)
    wall = time.perf_counter() - t0
    steps = np.mean([r["steps"] for r in out["rollouts"]]) if out["rollouts"] else float("nan")
    return out["n_completed"] / wall * 60.0, float(steps)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bc-steps", type=int, default=300)
    ap.add_argument("--rollouts", type=int, default=4)
    ap.add_argument("--skip-diffusion", action="store_true")
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    args = ap.parse_args()
    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))
    where = f"{args.device}, {torch.get_num_threads()} thread(s)"
    rows = []
    for encoder, hidden, batch, label in (
        ("vit_small", [1024, 1024], 100, "bc_gmm, ViT-S 384-d"),
        ("resnet_tiny", [256, 256], 64, "bc_gmm_tiny, 128-d"),
    ):
        rows.append(
            {
                "benchmark": "BC-GMM training on cached features",
                "config": f"{label}, batch {batch}",
                "value": round(bc_iterations_per_s(encoder, hidden, batch, args.bc_steps, args.device), 1),
                "unit": "it/s",
                "note": where,
            }
        )
    rows.append(
        {
            "benchmark": "feature caching (frozen encoder)",
            "config": "resnet_tiny, 64 px",
            "value": round(caching_frames_per_s("resnet_tiny", 512, 64), 1),
            "unit": "frames/s",
            "note": where,
        }
    )
    for workers in (0, 2):
        per_min, steps = rollouts_per_minute(args.rollouts, workers)
        rows.append(
            {
                "benchmark": "rollouts stack_two_layer (BC-GMM tiny)",
                "config": f"{args.rollouts} eps, {'inline' if workers == 0 else f'{workers} workers'}",
                "value": round(per_min, 2),
                "unit": "eps/min",
                "note": f"64 px, {steps:.0f} steps/ep, incl. worker start-up",
            }
        )
    if not args.skip_diffusion:
        try:
            import sys

            sys.path.insert(0, str(Path(__file__).resolve().parent))
            from _diffusion import bench_diffusion
        except ImportError:
            print("(bench/_diffusion.py not found: Diffusion Policy rows skipped)")
        else:
            rows += bench_diffusion(device=args.device)
    print(f"{'benchmark':52s} {'config':40s} {'value':>10s}  {'unit':9s} note")
    for r in rows:
        print(f"{r['benchmark']:52s} {r['config']:40s} {r['value']:>10}  {r['unit']:9s} {r['note']}")


if __name__ == "__main__":
    main()
