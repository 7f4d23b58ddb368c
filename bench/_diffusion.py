"""Diffusion Policy benchmarks: training steps/s (through the one Trainer) and per-chunk inference latency.

``bench_diffusion() -> list[dict]`` rows are printed by ``bench/bench_policy.py``; run this file alone
for just these rows (``python bench/_diffusion.py [--sizes tiny default] [--device cpu|cuda]``).

Sizes: ``tiny`` = r900ssl/configs/policy/diffusion_tiny.yaml (resnet_tiny, 64 px, down_dims [32, 64, 128]);
``default`` = r900ssl/configs/policy/diffusion.yaml (ResNet18-GN, 128 px, down_dims [512, 1024, 2048], the
original hybrid's ~250M-parameter UNet). Latency is one ``predict_action`` call (encode 2 frames +
the reverse process + unnormalise), batch 1, EMA nets; DDPM runs all 100 steps, DDIM 10.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

CONFIG_DIR = Path(__file__).resolve().parents[1] / "r900ssl" / "configs" / "policy"


def policy_config(size: str) -> dict[str, Any]:
    """The policy kwargs of r900ssl/configs/policy/diffusion[_tiny].yaml (what train_policy builds)."""
    from omegaconf import OmegaConf

    cfg = OmegaConf.load(CONFIG_DIR / "diffusion.yaml")
    if size == "tiny":  # diffusion_tiny.yaml = diffusion.yaml + its own keys (its defaults list)
        tiny = OmegaConf.load(CONFIG_DIR / "diffusion_tiny.yaml")
        tiny.pop("defaults")
        cfg = OmegaConf.merge(cfg, tiny)
    return OmegaConf.to_container(cfg, resolve=True)


def _build(size: str, **overrides: Any):
    from r900ssl.policies import build_policy

    kwargs = {k: v for k, v in policy_config(size).items() if k not in ("name", "train")}
    kwargs.update(overrides)
    torch.manual_seed(0)
    return build_policy("diffusion", **kwargs)


def _batch(policy, batch_size: int) -> dict[str, Any]:
    size = policy.obs_encoder.image_size
    g = torch.Generator().manual_seed(0)
    return {
        "obs": {
            "top_rgb": torch.randint(
                0, 256, (batch_size, policy.n_obs_steps, size, size, 3), dtype=torch.uint8, generator=g
            ),
            "proprio": torch.rand(batch_size, policy.n_obs_steps, 5, generator=g),
        },
        "action": torch.rand(batch_size, policy.horizon, 5, generator=g),
    }


def train_steps_per_s(size: str, batch_size: int, steps: int, device: str = "cpu") -> float:
    """Steps/s of ``Trainer.fit`` (AdamW + EMA update), timed between the first and last logged step."""
    from r900ssl.engine.trainer import Trainer, TrainerConfig

    policy = _build(size)
    batch = _batch(policy, batch_size)
    stamps: list[float] = []

    def on_log(step: int, metrics: dict[str, float]) -> None:
        stamps.append(time.perf_counter())

    cfg = TrainerConfig(max_steps=steps, batch_size=batch_size, optimizer="adamw", lr=1e-4, betas=(0.95, 0.999),
                        weight_decay=1e-6, warmup_steps=0, log_every=1, ckpt_every=10**9, progress=False,
                        device=device, resume=False)  # fmt: skip
    with tempfile.TemporaryDirectory() as run_dir:
        Trainer(policy, cfg, run_dir, [batch] * steps, on_log=on_log).fit()
    # The first step pays allocation / warm-up; the final checkpoint comes after the last log.
    return (len(stamps) - 2) / (stamps[-1] - stamps[1])


def chunk_latency_s(size: str, sampler: str, steps: int, repeats: int, device: str = "cpu") -> float:
    """Median seconds of one ``predict_action`` (one 16-step chunk, 8 executed)."""
    policy = _build(size, sampler=sampler, num_inference_steps=steps, sample_seed=0).to(device).eval()
    size_px = policy.obs_encoder.image_size
    obs = {
        "top_rgb": np.zeros((policy.n_obs_steps, size_px, size_px, 3), np.uint8),
        "proprio": np.zeros((policy.n_obs_steps, 5), np.float32),
    }
    policy.predict_action(obs)  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        policy.predict_action(obs)
        if device.startswith("cuda"):
            torch.cuda.synchronize()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def bench_diffusion(sizes: tuple[str, ...] | None = None, device: str | None = None) -> list[dict]:
    """Rows ``{"benchmark", "config", "value", "unit", "note"}`` for bench/bench_policy.py's table.

    ``sizes`` default: ``tiny`` and ``default`` on a GPU, ``tiny`` only on a CPU (the default size takes
    about 20 minutes there; ask for it with ``sizes=("tiny", "default")``).
    """
    device = device or ("cuda" if torch.cuda.is_available() else "cpu")
    if sizes is None:
        sizes = ("tiny", "default") if device.startswith("cuda") else ("tiny",)
    plan = {  # size -> (train batch, train steps, latency repeats)
        "tiny": (16, 12, 5),
        "default": (8 if device == "cpu" else 64, 4 if device == "cpu" else 20, 1 if device == "cpu" else 5),
    }
    rows = []
    threads = torch.get_num_threads()
    where = f"{device}, {threads} thread(s)"
    for size in sizes:
        batch, steps, repeats = plan[size]
        rows.append({
            "benchmark": "diffusion policy training", "config": f"{size}, batch {batch}",
            "value": round(train_steps_per_s(size, batch, steps, device), 3), "unit": "steps/s", "note": where,
        })  # fmt: skip
        for sampler, n in (("ddpm", 100), ("ddim", 10)):
            rows.append({
                "benchmark": f"diffusion policy chunk latency ({sampler.upper()} {n} steps)", "config": size,
                "value": round(chunk_latency_s(size, sampler, n, repeats, device), 4), "unit": "s/chunk",
                "note": f"{where}; 16 predicted, 8 executed",
            })  # fmt: skip
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--sizes",
        nargs="+",
        default=None,
        choices=["tiny", "default"],
        help="default: tiny and default on a GPU, tiny on a CPU",
    )
    parser.add_argument("--device", default=None, help="cpu | cuda (default: cuda when available)")
    args = parser.parse_args()
    rows = bench_diffusion(tuple(args.sizes) if args.sizes else None, args.device)
    print(f"{'benchmark':48s} {'config':18s} {'value':>10s}  unit      note")
    for r in rows:
        print(f"{r['benchmark']:48s} {r['config']:18s} {r['value']:>10}  {r['unit']:9s} {r['note']}")


if __name__ == "__main__":
    main()
