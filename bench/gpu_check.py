"""One prepared check of the paper-scale code paths on one GPU, in at most about 8 minutes, no downloads:

    make gpu-check                                   # = python bench/gpu_check.py --out gpu_check.json
    python bench/gpu_check.py --dry-run --out /tmp/gpu_check.json   # tiny models, one step, CPU, gloo

It prints, and writes as JSON:
  device     the GPU's name, driver and memory (nvidia-smi), torch and CUDA versions
  train      images/s and MFU of a training step through the toolkit (Trainer + objective, bf16 autocast,
             torch.compile, views already on the GPU) at batch 256: MoCo v3 ViT-S/16, DINO ViT-S/16
             (2 x 224 + 8 x 96 crops), MAE ViT-S/16, MoCo v3 ResNet-50. FLOPs are counted over one real step
             (bench_pretrain.step_flops); the peak is the bf16 dense figure of the exact GPU model.
  augment    samples/s of the MoCo v3 batch augmentation (r900ssl.data.views.BatchAugment) on the GPU
  loader     samples/s of the MoCo v3 two-view loader with 8 workers from shards generated here
  ddp        a one-process NCCL process group: init, a DDP forward/backward/step, an all_reduce
Each part that fails is recorded with its one-line error and the others still run; parts that would
overrun the time budget are skipped and marked so.
``--dry-run`` runs every part with a tiny encoder, one timed step, on the CPU with gloo instead of NCCL.
"""

from __future__ import annotations

import argparse
import json
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

import torch
from torch import nn

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_pretrain as bp

# (objective, encoder, encoder options, DINO crops): the paper cells, as r900ssl/configs/experiment/*.yaml build them
CELLS = [
    ("moco_v3", "vit_small", {"num_heads": 12}),
    ("dino", "vit_small", {"num_heads": 6}),
    ("mae", "vit_small", {"num_heads": 6}),
    ("moco_v3", "resnet50", {}),
]
DINO_CROPS = {"n_local": 8, "local_size": 96}


def nvidia_smi() -> dict:
    """Name, driver and memory of GPU 0 from nvidia-smi (``None`` values without one)."""
    if shutil.which("nvidia-smi") is None:
        return {"name": None, "driver": None, "memory": None}
    out = subprocess.run(
        ["nvidia-smi", "--query-gpu=name,driver_version,memory.total", "--format=csv,noheader"],
        capture_output=True,
        text=True,
        check=False,
    ).stdout.strip()
    fields = [f.strip() for f in out.splitlines()[0].split(",")] if out else [None] * 3
    return dict(zip(("name", "driver", "memory"), fields, strict=False))


def sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def views_for(objective: str, batch: int, size: int, local: int, n_local: int, device) -> list[torch.Tensor]:
    """Normalised float views of the objective's recipe, made on the device (random pixels)."""
    g = torch.Generator(device="cpu").manual_seed(0)
    shapes = {"moco_v3": [size] * 2, "mae": [size], "dino": [size] * 2 + [local] * n_local}[objective]
    return [torch.randn(batch, 3, s, s, generator=g).to(device) for s in shapes]


def train_rate(objective, encoder, enc_kwargs, args, device, peak) -> dict:
    """Images/s and MFU of the toolkit's training step on device-resident views."""
    local = args.local_size
    views = views_for(objective, args.batch_size, args.image_size, local, args.n_local, device)
    kwargs = dict(enc_kwargs, image_size=args.image_size)
    heads = dict(bp.SMOKE_HEADS[objective]) if args.dry_run else {}
    if args.dry_run:
        kwargs.pop("num_heads", None)
    counted = bp._counted_flops(objective, encoder, kwargs, heads, views, device)
    rate = bp.toolkit_rate(
        objective,
        encoder,
        kwargs,
        heads,
        bp.CycleBatches([{"views": views}]),
        args.steps,
        args.warmup,
        device,
        args.precision,
        args.compile,
    )[0]
    return {
        "objective": objective,
        "encoder": encoder,
        "batch": args.batch_size,
        "precision": args.precision,
        "compile": args.compile,
        "images_per_s": rate,
        "gflops_per_image": counted / 1e9,
        "mfu": counted * rate / peak if peak else None,
    }


def augment_rate(args, device) -> dict:
    """Samples/s of the MoCo v3 batch augmentation (two views) on uint8 views already on the device."""
    from r900ssl.data.views import build_views

    _, augment = build_views("moco_v3", image_size=args.image_size, seed=0, photometric="batch")
    augment = augment.to(device)
    g = torch.Generator().manual_seed(0)
    views = [
        torch.randint(
            0, 256, (args.batch_size, 3, args.image_size, args.image_size), generator=g, dtype=torch.uint8
        ).to(device)
        for _ in range(2)
    ]
    with torch.no_grad():
        for _ in range(args.warmup):
            augment(views)
        sync(device)
        t0 = time.perf_counter()
        for _ in range(args.steps):
            augment(views)
        sync(device)
    return {"samples_per_s": args.batch_size * args.steps / (time.perf_counter() - t0)}


def loader_rate(args, device, folder: Path) -> dict:
    """Samples/s (wall) of the MoCo v3 two-view loader with ``args.workers`` workers from generated shards."""
    from r900ssl.data.loader import make_frame_loader
    from r900ssl.data.views import build_views

    shards = bp.make_shards(folder / "shards", args.shard_frames, args.shard_size)
    cpu_tf, _ = build_views("moco_v3", image_size=args.image_size, seed=0, photometric="batch")
    loader = make_frame_loader(
        shards,
        cpu_tf,
        args.batch_size,
        shuffle=1000,
        num_workers=args.workers,
        resampled=True,
        seed=0,
        drop_last=True,
        pin_memory=device.type == "cuda",
    )
    it = iter(loader)
    for _ in range(max(1, args.workers)):  # every worker has started and delivered once
        next(it)
    t0, n = time.perf_counter(), 0
    for _ in range(args.loader_batches):
        n += len(next(it)["views"][0])
    return {
        "workers": args.workers,
        "batch": args.batch_size,
        "samples_per_s": n / (time.perf_counter() - t0),
    }


def ddp_step(device, backend: str) -> dict:
    """A one-process process group on ``backend``: init, one DDP step, one all_reduce, teardown."""
    import torch.distributed as tdist

    with socket.socket() as s:  # a free port for the rendezvous
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.perf_counter()
    tdist.init_process_group(backend, init_method=f"tcp://127.0.0.1:{port}", rank=0, world_size=1)
    try:
        model = nn.Linear(64, 64).to(device)
        ddp = nn.parallel.DistributedDataParallel(
            model, device_ids=[device.index] if device.type == "cuda" else None
        )
        opt = torch.optim.SGD(ddp.parameters(), lr=0.1)
        loss = ddp(torch.randn(32, 64, device=device)).square().mean()
        loss.backward()
        opt.step()
        t = torch.ones(1, device=device)
        tdist.all_reduce(t)
        sync(device)
        ok = bool(t.item() == 1.0) and all(torch.isfinite(p).all() for p in model.parameters())
    finally:
        tdist.destroy_process_group()
    return {"backend": backend, "ok": ok, "seconds": time.perf_counter() - t0, "loss": float(loss.detach())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="gpu_check.json", help="JSON report")
    ap.add_argument("--dry-run", action="store_true", help="tiny encoders, one step, CPU, gloo")
    ap.add_argument("--budget-s", type=float, default=480.0, help="skip parts that would start after this")
    ap.add_argument("--batch-size", type=int, default=256, help="per GPU")
    ap.add_argument("--steps", type=int, default=20, help="timed steps per measurement")
    ap.add_argument("--warmup", type=int, default=5, help="untimed steps first (compilation)")
    ap.add_argument("--workers", type=int, default=8, help="loader workers")
    ap.add_argument(
        "--peak-tflops", type=float, default=None, help="bf16 dense peak of a GPU not in the table"
    )
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    if args.dry_run:
        device = torch.device("cpu")
        args.batch_size, args.steps, args.warmup, args.workers = 4, 1, 1, 1
        args.image_size, args.local_size, args.n_local = 32, 16, 2
        args.precision, args.compile = "bf16", False
        args.shard_frames, args.shard_size, args.loader_batches = 32, 64, 2
        cells = [("moco_v3", "vit_tiny", {}), ("dino", "vit_tiny", {}), ("mae", "vit_tiny", {})]
        cells.append(("moco_v3", "resnet_tiny", {}))
        backend = "gloo"
    else:
        if not torch.cuda.is_available():
            print("gpu_check: no CUDA device (use --dry-run on a CPU)", file=sys.stderr)
            return 2
        device = torch.device("cuda", 0)
        args.image_size, args.local_size, args.n_local = 224, DINO_CROPS["local_size"], DINO_CROPS["n_local"]
        args.precision, args.compile = "bf16", True
        args.shard_frames, args.shard_size, args.loader_batches = 2048, 256, 20
        cells = CELLS
        backend = "nccl"
        torch.backends.cudnn.benchmark = True
    torch.manual_seed(0)
    smi = nvidia_smi()
    peak = bp.peak_flops(device, args.peak_tflops)
    report = {
        "device": {
            **smi,
            "torch_name": torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu",
            "torch": torch.__version__,
            "cuda": torch.version.cuda,
            "peak_bf16_tflops": peak / 1e12 if peak else None,
        },
        "dry_run": args.dry_run,
        "train": [],
    }
    print(f"# gpu_check: {report['device']}")

    def part(name, fn, reserve_s):
        """Run one part unless it would start past the budget; record its result or one-line error."""
        elapsed = time.perf_counter() - t_start
        if elapsed + reserve_s > args.budget_s:
            result = {"skipped": f"time budget: {elapsed:.0f} s used of {args.budget_s:.0f} s"}
        else:
            t0 = time.perf_counter()
            try:
                result = fn()
            except Exception as err:  # noqa: BLE001 - a failing part must not hide the others' results
                result = {
                    "error": f"{type(err).__name__}: {str(err).strip().splitlines()[0] if str(err) else ''}"
                }
                traceback.print_exc()
            result["seconds"] = time.perf_counter() - t0
            if device.type == "cuda":
                torch.cuda.empty_cache()
        print(f"{name:<22} {json.dumps(result, default=float)}")
        sys.stdout.flush()
        return result

    for objective, encoder, enc_kwargs in cells:
        row = part(
            f"train {objective}/{encoder}",
            lambda o=objective, e=encoder, k=enc_kwargs: train_rate(o, e, k, args, device, peak),
            reserve_s=0 if args.dry_run else 60,
        )
        report["train"].append({"objective": objective, "encoder": encoder, **row})
    report["augment"] = part("augment moco_v3", lambda: augment_rate(args, device), reserve_s=10)
    with tempfile.TemporaryDirectory() as tmp:
        report["loader"] = part(
            f"loader {args.workers} workers", lambda: loader_rate(args, device, Path(tmp)), reserve_s=30
        )
    report["ddp"] = part(f"ddp {backend}", lambda: ddp_step(device, backend), reserve_s=5)
    report["elapsed_s"] = time.perf_counter() - t_start
    Path(args.out).write_text(json.dumps(report, indent=2, default=float) + "\n")
    print(f"# wrote {args.out} ({report['elapsed_s']:.0f} s)")
    for row in report["train"]:
        if "images_per_s" in row:
            mfu = f"{row['mfu']:.1%}" if row.get("mfu") is not None else "n/a"
            print(
                f"#   {row['objective']:<8} {row['encoder']:<12} {row['images_per_s']:>9.1f} img/s  MFU {mfu}"
            )
    failed = [k for k in ("augment", "loader", "ddp") if "error" in report[k]]
    failed += [f"train {r['objective']}/{r['encoder']}" for r in report["train"] if "error" in r]
    return 1 if failed or not report["ddp"].get("ok", False) else 0


if __name__ == "__main__":
    sys.exit(main())
