"""Data benchmark: sharding throughput and peak RSS, decoder speed, MoCo v3 two-view loader
throughput against the plain torchvision ImageFolder + PIL baseline, and the two CPU targets side by
side: the two-view loader's samples/s per core, and sharding a 720p H.264 video against
``ffmpeg -threads 1 -i IN -vf scale=-2:256 -q:v 3 -f image2pipe -c:v mjpeg -`` on the same file in
the same run (alternating; the row is skipped with a note when ffmpeg is not on PATH).

    .venv/bin/python bench/bench_data.py            # default: about 1-2 minutes on one core
    .venv/bin/python bench/bench_data.py --frames 300 1200 --samples 1500 --baseline-samples 200
    # the loader of another checkout beside this one's, alternating in fresh processes:
    mkdir -p /tmp/before && git archive main | tar -x -C /tmp/before
    .venv/bin/python bench/bench_data.py --before /tmp/before

All rates are *per core*: work divided by the CPU time (user + sys) of the process doing it, which
is fairer than wall time on a shared machine; wall-time rates are printed beside them. Every
measurement runs in one process with one thread (OMP_NUM_THREADS=1, cv2.setNumThreads(1),
torch.set_num_threads(1)). Numbers are noisy when other jobs share the machine.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import platform
import random
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2
import numpy as np
import torch

cv2.setNumThreads(1)
torch.set_num_threads(1)


def make_video(path: Path, frames: int, size=(1280, 720), fps=30.0, seed=0) -> None:
    """A synthetic 720p scene: a textured static background (the cell) and moving objects."""
    rng = np.random.default_rng(seed)
    w, h = size
    small = rng.integers(0, 256, (h // 16, w // 16, 3), dtype=np.uint8)
    background = cv2.resize(small, size, interpolation=cv2.INTER_CUBIC)
    background = cv2.add(background, rng.integers(0, 12, (h, w, 3), dtype=np.uint8))
    objects = [
        (
            rng.uniform(0, w),
            rng.uniform(0, h),
            rng.uniform(-6, 6),
            rng.uniform(-6, 6),
            rng.integers(30, 90),
            tuple(int(c) for c in rng.integers(0, 256, 3)),
        )
        for _ in range(6)
    ]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
    for t in range(frames):
        img = background.copy()
        for x, y, vx, vy, r, colour in objects:
            cx, cy = int((x + vx * t) % w), int((y + vy * t) % h)
            cv2.circle(img, (cx, cy), int(r), colour, -1)
            cv2.rectangle(img, (cx - 20, cy - 20), (cx + 20, cy + 20), (255 - colour[0], 80, colour[2]), 3)
        writer.write(img)
    writer.release()


SHARD_CHILD = """
import json, resource, sys, time
import tqdm  # imported by ShardingRun.run: an import is not sharding work
from r900ssl.data.sharding import ShardingRun, ShardSettings
def cpu_s():  # user + sys of this process and its children (threads included)
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime
video, out, fps_ = sys.argv[1], sys.argv[2], int(sys.argv[3])
t0, c0 = time.perf_counter(), cpu_s()
index = ShardingRun(video, out, ShardSettings(resize=256, jpeg_quality=90, frames_per_shard=fps_), progress=False).run()
wall, cpu = time.perf_counter() - t0, cpu_s() - c0
# VmHWM (peak resident set of this process image): ru_maxrss would include the parent's RSS at fork.
with open("/proc/self/status") as f:
    rss = next(int(line.split()[1]) for line in f if line.startswith("VmHWM:")) / 1024
print(json.dumps({"frames": index["total_frames"], "wall": wall, "cpu": cpu, "rss_mb": rss,
                  "bytes": sum(s["bytes"] for s in index["shards"])}))
"""


def shard_video(video: Path, out: Path) -> dict:
    """Shard ``video`` with ``ShardingRun`` (workers=1) in a fresh process; its rates and peak RSS."""
    shutil.rmtree(out, ignore_errors=True)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(
        [sys.executable, "-c", SHARD_CHILD, str(video), str(out), "1000"],
        capture_output=True,
        text=True,
        env=env,
        check=True,
    )
    return json.loads(proc.stdout.strip().splitlines()[-1])


def bench_sharding(tmp: Path, lengths: list[int]) -> list[dict]:
    rows = []
    for n in lengths:
        video = tmp / f"cell_{n}.mp4"
        t0 = time.perf_counter()
        make_video(video, n)
        made = time.perf_counter() - t0
        out = tmp / f"shards_{n}"
        r = shard_video(video, out)
        r.update(input_frames=n, video_mb=video.stat().st_size / 2**20, make_s=made, out=str(out))
        rows.append(r)
    return rows


FFMPEG_BASELINE = "-threads 1 -i IN -vf scale=-2:256 -q:v 3 -f image2pipe -c:v mjpeg -"


def child_cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def ffmpeg_frames(ffmpeg: str, video: Path) -> dict:
    """``ffmpeg FFMPEG_BASELINE`` on ``video``: one decoder thread, scale to 256 px high, MJPEG q:v 3
    to a pipe (counted, then dropped). CPU = the ffmpeg process's user + sys."""
    cmd = [ffmpeg, "-nostdin", "-hide_banner", "-loglevel", "error"] + FFMPEG_BASELINE.split()
    cmd[cmd.index("IN")] = str(video)
    c0, t0 = child_cpu_s(), time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE)
    frames, tail = 0, b""
    while chunk := proc.stdout.read(1 << 20):  # JPEG end markers; MJPEG frames hold no stuffed FFD9
        data = tail + chunk
        frames += data.count(b"\xff\xd9")
        tail = data[-1:]
    if proc.wait():
        raise RuntimeError(f"ffmpeg exited with {proc.returncode}")
    return {"frames": frames, "cpu": child_cpu_s() - c0, "wall": time.perf_counter() - t0}


def bench_h264_vs_ffmpeg(tmp: Path, frames: int, repeats: int) -> dict | None:
    """The sharder against the ffmpeg pipeline on the same 720p H.264 file, alternating
    ``repeats`` times (on a shared machine the per-pair ratio is steadier than either rate)."""
    ffmpeg = shutil.which("ffmpeg")
    if ffmpeg is None:
        return None
    raw = tmp / f"cell_{frames}_mp4v.mp4"
    make_video(raw, frames)
    video = tmp / f"cell_{frames}_h264.mp4"
    subprocess.run(
        [
            ffmpeg,
            "-nostdin",
            "-y",
            "-loglevel",
            "error",
            "-i",
            str(raw),
            "-c:v",
            "libx264",
            "-pix_fmt",
            "yuv420p",
        ]
        + ["-preset", "veryfast", "-crf", "23", str(video)],
        check=True,
    )
    ours, theirs = [], []
    for _ in range(repeats):
        theirs.append(ffmpeg_frames(ffmpeg, video))
        ours.append(shard_video(video, tmp / "shards_h264"))
    ratios = [(o["frames"] / o["cpu"]) / (t["frames"] / t["cpu"]) for o, t in zip(ours, theirs)]
    return {
        "frames": ours[0]["frames"],
        "ffmpeg_frames": theirs[0]["frames"],
        "ours": statistics.median(o["frames"] / o["cpu"] for o in ours),
        "ours_all": [o["frames"] / o["cpu"] for o in ours],
        "ours_wall": statistics.median(o["frames"] / o["wall"] for o in ours),
        "ffmpeg": statistics.median(t["frames"] / t["cpu"] for t in theirs),
        "ffmpeg_all": [t["frames"] / t["cpu"] for t in theirs],
        "ffmpeg_wall": statistics.median(t["frames"] / t["wall"] for t in theirs),
        "ratio": statistics.median(ratios),
        "ratios": ratios,
        "video_mb": video.stat().st_size / 2**20,
    }


def bench_decoders(jpegs: list[bytes], repeat: int) -> dict[str, float]:
    from PIL import Image

    def pil(b):
        return np.asarray(Image.open(io.BytesIO(b)).convert("RGB"))

    def pil_draft(b):
        im = Image.open(io.BytesIO(b))
        im.draft("RGB", (im.width // 2, im.height // 2))
        return np.asarray(im.convert("RGB"))

    def cv(b):
        return cv2.cvtColor(cv2.imdecode(np.frombuffer(b, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)

    def cv_reduced(b):
        img = cv2.imdecode(np.frombuffer(b, np.uint8), cv2.IMREAD_REDUCED_COLOR_2)
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)

    out = {}
    for name, fn in [
        ("PIL open+convert", pil),
        ("PIL draft 1/2", pil_draft),
        ("cv2.imdecode", cv),
        ("cv2 IMREAD_REDUCED_COLOR_2", cv_reduced),
    ]:
        for b in jpegs[:5]:
            fn(b)
        c0 = time.process_time()
        for _ in range(repeat):
            for b in jpegs:
                fn(b)
        out[name] = repeat * len(jpegs) / (time.process_time() - c0)
    return out


def moco_v3_pil_transforms():
    """MoCo v3's reference augmentation (moco-v3/main_moco.py, moco/loader.py), in PIL."""
    import torchvision.transforms as T
    from PIL import ImageFilter, ImageOps

    class GaussianBlur:
        def __init__(self, sigma=(0.1, 2.0)):
            self.sigma = sigma

        def __call__(self, x):
            return x.filter(ImageFilter.GaussianBlur(radius=random.uniform(*self.sigma)))

    class Solarize:
        def __call__(self, x):
            return ImageOps.solarize(x)

    normalize = T.Normalize(mean=[0.485, 0.456, 0.406], std=[0.229, 0.224, 0.225])

    def aug(blur_p, solar_p):
        return T.Compose(
            [
                T.RandomResizedCrop(224, scale=(0.08, 1.0)),
                T.RandomApply([T.ColorJitter(0.4, 0.4, 0.2, 0.1)], p=0.8),
                T.RandomGrayscale(p=0.2),
                T.RandomApply([GaussianBlur()], p=blur_p),
                T.RandomApply([Solarize()], p=solar_p),
                T.RandomHorizontalFlip(),
                T.ToTensor(),
                normalize,
            ]
        )

    a1, a2 = aug(1.0, 0.0), aug(0.1, 0.2)
    return lambda x: (a1(x), a2(x))


def bench_baseline(folder: Path, samples: int, batch_size: int) -> dict[str, float]:
    import torchvision

    ds = torchvision.datasets.ImageFolder(str(folder), transform=moco_v3_pil_transforms())
    loader = torch.utils.data.DataLoader(ds, batch_size=batch_size, shuffle=True, num_workers=0)
    n, c0, t0 = 0, time.process_time(), time.perf_counter()
    while n < samples:
        for (v1, _v2), _ in loader:
            n += v1.shape[0]
            if n >= samples:
                break
    return {"samples": n, "per_core": n / (time.process_time() - c0), "wall": n / (time.perf_counter() - t0)}


def bench_ours(
    shards: str, samples: int, batch_size: int, photometric: str = "batch", batch_part: bool = True
) -> tuple[dict[str, float], dict[str, float] | None, list]:
    from r900ssl.data.loader import make_frame_loader
    from r900ssl.data.views import build_views

    cpu, batch_aug = build_views("moco_v3", image_size=224, seed=0, photometric=photometric)
    loader = make_frame_loader(
        shards, cpu, batch_size=batch_size, shuffle=1000, resampled=True, num_workers=0
    )
    batches = []
    n, c0, t0 = 0, time.process_time(), time.perf_counter()
    for batch in loader:
        n += len(batch["key"])
        if len(batches) < 4:
            batches.append(batch["views"])
        if n >= samples:
            break
    cpu_part = {
        "samples": n,
        "per_core": n / (time.process_time() - c0),
        "wall": n / (time.perf_counter() - t0),
    }
    if not batch_part:
        return cpu_part, None, batches
    m, c0, t0 = 0, time.process_time(), time.perf_counter()
    with torch.no_grad():
        for views in batches:
            batch_aug(views)
            m += views[0].shape[0]
    batch_part = {
        "samples": m,
        "per_core": m / (time.process_time() - c0),
        "wall": m / (time.perf_counter() - t0),
    }
    return cpu_part, batch_part, batches


LOADER_CHILD = """
import json, os, sys, time
os.environ.setdefault("OMP_NUM_THREADS", "1")
import cv2, torch
cv2.setNumThreads(1)
torch.set_num_threads(1)
import r900ssl
from r900ssl.data.loader import make_frame_loader
from r900ssl.data.views import build_views
shards, samples, batch_size, runs = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
def run():  # the measurement of bench_ours(batch_part=False)
    cpu, _ = build_views("moco_v3", image_size=224, seed=0)
    loader = make_frame_loader(
        shards, cpu, batch_size=batch_size, shuffle=1000, resampled=True, num_workers=0
    )
    n, c0 = 0, time.process_time()
    for batch in loader:
        n += len(batch["key"])
        if n >= samples:
            break
    return n / (time.process_time() - c0)
first = run()
print(json.dumps({"first": first, "steady": [run() for _ in range(runs)], "code": r900ssl.__file__}))
"""


def loader_child(tree: Path, shards: str, samples: int, batch_size: int, runs: int) -> dict:
    """The two-view loader's rates in a fresh process that imports ``r900ssl`` from ``tree``: one first
    run (it faults the buffers in), then ``runs`` steady runs, samples/s per core each."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(tree)}
    proc = subprocess.run(
        [sys.executable, "-P", "-c", LOADER_CHILD, shards, str(samples), str(batch_size), str(runs)],
        capture_output=True,
        text=True,
        env=env,
        cwd=tree,
        check=True,
    )
    return json.loads(proc.stdout.strip().splitlines()[-1])


def bench_loader_before_after(before: Path, shards: str, samples: int, batch_size: int, repeats: int) -> dict:
    """The loader of the checkout ``before`` against this one's, alternating ``repeats`` times, each in a
    fresh process of 1 + 2 runs; per-pair ratio = median steady rate after / before."""
    after = Path(__file__).resolve().parents[1]
    runs: dict[str, list[dict]] = {"before": [], "after": []}
    for _ in range(repeats):
        for side, tree in (("before", before), ("after", after)):
            runs[side].append(loader_child(tree, shards, samples, batch_size, runs=2))
    out: dict = {"ratios": []}
    for side, children in runs.items():
        steady = [r for child in children for r in child["steady"]]
        out[side] = {
            "code": children[0]["code"],
            "steady": steady,
            "median": statistics.median(steady),
            "first": statistics.median(child["first"] for child in children),
        }
    for b, a in zip(runs["before"], runs["after"]):
        out["ratios"].append(statistics.median(a["steady"]) / statistics.median(b["steady"]))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, nargs="+", default=[300, 900], help="720p video lengths to shard")
    ap.add_argument("--samples", type=int, default=1024, help="two-view samples for our loader")
    ap.add_argument("--baseline-samples", type=int, default=128, help="two-view samples for the PIL baseline")
    ap.add_argument("--batch-size", type=int, default=64)
    ap.add_argument(
        "--h264-frames", type=int, default=600, help="720p H.264 frames for the ffmpeg comparison"
    )
    ap.add_argument("--repeats", type=int, default=3, help="alternating runs of each target measurement")
    ap.add_argument("--keep", help="keep the generated data in this directory")
    ap.add_argument(
        "--before",
        type=Path,
        help="a checkout of other code (e.g. `git archive main | tar -x -C DIR`): its two-view loader is "
        "measured beside this one's, alternating in fresh processes",
    )
    args = ap.parse_args()
    if args.before is not None and not (args.before / "r900ssl" / "data" / "loader.py").is_file():
        ap.error(
            f"--before {str(args.before)!r} holds no r900ssl/data/loader.py, expected a checkout of r900ssl"
        )
    tmp_ctx = tempfile.TemporaryDirectory(prefix="r900ssl-bench-")
    tmp = Path(args.keep) if args.keep else Path(tmp_ctx.name)
    tmp.mkdir(parents=True, exist_ok=True)

    shard_rows = bench_sharding(tmp, args.frames)
    shards_dir = shard_rows[-1]["out"]

    # The baseline reads the very same 256-px frames, as JPEG files in an ImageFolder.
    import webdataset as wds

    folder = tmp / "imagefolder" / "cell"
    folder.mkdir(parents=True, exist_ok=True)
    jpegs = []
    for sample in wds.WebDataset(f"{shards_dir}/frames-000000.tar", shardshuffle=False):
        (folder / f"{sample['__key__']}.jpg").write_bytes(sample["jpg"])
        jpegs.append(sample["jpg"])
    h, w = cv2.imdecode(np.frombuffer(jpegs[0], np.uint8), cv2.IMREAD_COLOR).shape[:2]
    decoders = bench_decoders(jpegs[:200], repeat=3)
    ours_cpu, ours_batch, _ = bench_ours(f"{shards_dir}", args.samples, args.batch_size)
    # The target is the loader's steady rate: the runs after the first one above (whose first batches
    # fault the process's buffers in; it is printed beside them).
    loader_runs = [
        bench_ours(f"{shards_dir}", args.samples, args.batch_size, batch_part=False)[0]["per_core"]
        for _ in range(args.repeats)
    ]
    before_after = (
        None
        if args.before is None
        else bench_loader_before_after(
            args.before, f"{shards_dir}", args.samples, args.batch_size, args.repeats
        )
    )
    versus = bench_h264_vs_ffmpeg(tmp, args.h264_frames, args.repeats)
    all_cpu, all_norm, _ = bench_ours(f"{shards_dir}", args.samples // 2, args.batch_size, photometric="cpu")
    base = bench_baseline(tmp / "imagefolder", args.baseline_samples, args.batch_size)

    print(
        f"\n# r900ssl data benchmark  ({platform.processor() or platform.machine()}, {os.cpu_count()} CPUs visible, "
        f"1 thread per measurement; shared machine: expect noise)\n"
    )
    print("## Sharding a synthetic 720p mp4 (mp4v) -> 256-px JPEG q90 shards, workers=1")
    print("| input frames | video MB | frames/s per core | frames/s wall | peak RSS MB | output MB |")
    print("|---:|---:|---:|---:|---:|---:|")
    for r in shard_rows:
        print(
            f"| {r['frames']} | {r['video_mb']:.1f} | {r['frames'] / r['cpu']:.0f} | {r['frames'] / r['wall']:.0f} | "
            f"{r['rss_mb']:.0f} | {r['bytes'] / 2**20:.1f} |"
        )
    print(f"\n## JPEG decoding of {h}x{w} frames (images/s per core)")
    print("| decoder | images/s |")
    print("|---|---:|")
    for name, rate in decoders.items():
        print(f"| {name} | {rate:.0f} |")
    print("\n## MoCo v3 two-view samples at 224 px from 256-px frames (samples/s per core)")
    print("| pipeline | samples/s per core | samples/s wall | x baseline |")
    print("|---|---:|---:|---:|")
    b = base["per_core"]
    print(
        f"| baseline: torchvision ImageFolder + PIL MoCo v3 transforms | {b:.1f} | {base['wall']:.1f} | 1.0 |"
    )
    print(
        f"| r900ssl loader, CPU part (decode + 2x crop/flip/resize) | {ours_cpu['per_core']:.0f} | "
        f"{ours_cpu['wall']:.0f} | {ours_cpu['per_core'] / b:.1f} |"
    )
    print(
        f"| r900ssl batch part (jitter/gray/blur/solarize/normalise) on CPU | {ours_batch['per_core']:.0f} | "
        f"{ours_batch['wall']:.0f} | {ours_batch['per_core'] / b:.1f} |"
    )
    both = 1 / (1 / ours_cpu["per_core"] + 1 / ours_batch["per_core"])
    print(f"| r900ssl both parts on CPU | {both:.0f} | - | {both / b:.1f} |")
    print(
        f"| r900ssl photometric=cpu: CPU part (decode + crop + OpenCV uint8 photometric) | "
        f"{all_cpu['per_core']:.0f} | {all_cpu['wall']:.0f} | {all_cpu['per_core'] / b:.1f} |"
    )
    whole = 1 / (1 / all_cpu["per_core"] + 1 / all_norm["per_core"])
    print(
        f"| r900ssl photometric=cpu: + batch normalisation, all on CPU | {whole:.0f} | - | {whole / b:.1f} |"
    )
    print("\nWith photometric=batch (the default) the batch part runs on the training device: on a GPU")
    print(
        "the CPU cost per sample is the CPU-part row. Without a GPU, photometric=cpu is the fast all-CPU choice."
    )

    print(
        f"\n## CPU targets, side by side (per core = work / CPU s, one thread; median of {args.repeats} runs)"
    )
    print("| measurement | ours per core | baseline per core | ours / baseline | target | met |")
    print("|---|---:|---:|---:|---|:---:|")
    loader = statistics.median(loader_runs)
    print(
        f"| MoCo v3 two-view loader (tar, shuffle, decode, 2 crops, flip, collate), 256-px shards, samples/s "
        f"| {loader:.0f} | {b:.1f} (torchvision ImageFolder + PIL, with photometric) | {loader / b:.1f} "
        f"| >= 1200 samples/s | {'yes' if loader >= 1200 else 'no'} |"
    )
    if versus is None:
        print("| sharding 720p H.264 vs ffmpeg | skipped: no ffmpeg on PATH | - | - | >= 0.9x ffmpeg | - |")
    else:
        print(
            f"| sharding {versus['frames']} frames of 720p H.264 -> 256-px JPEG shards, frames/s "
            f"| {versus['ours']:.0f} | {versus['ffmpeg']:.0f} (`ffmpeg {FFMPEG_BASELINE}`) | {versus['ratio']:.2f} "
            f"| >= 0.9x ffmpeg | {'yes' if versus['ratio'] >= 0.9 else 'no'} |"
        )
    print(
        f"\nloader runs: {', '.join(f'{r:.0f}' for r in loader_runs)} samples/s per core, after a first run "
        f"in this process of {ours_cpu['per_core']:.0f} (the CPU-part row above)"
    )
    if versus is not None:
        print(
            "sharder runs: "
            + ", ".join(f"{r:.0f}" for r in versus["ours_all"])
            + "; ffmpeg runs: "
            + ", ".join(f"{r:.0f}" for r in versus["ffmpeg_all"])
            + "; per-pair ratios: "
            + ", ".join(f"{r:.2f}" for r in versus["ratios"])
            + f" frames/s per core (wall: {versus['ours_wall']:.0f} vs {versus['ffmpeg_wall']:.0f}; "
            f"ffmpeg wrote {versus['ffmpeg_frames']} frames; sharder CPU counted after its imports, "
            "ffmpeg's whole process)"
        )
    if before_after is not None:
        print(
            f"\n## Two-view loader, before / after (fresh processes, alternating {args.repeats} times; each "
            "1 first run + 2 steady runs; samples/s per core)"
        )
        print("| code | r900ssl imported from | steady runs | median | first runs (median) |")
        print("|---|---|---|---:|---:|")
        for side in ("before", "after"):
            r = before_after[side]
            print(
                f"| {side} | `{r['code']}` | {', '.join(f'{x:.0f}' for x in r['steady'])} | {r['median']:.0f} "
                f"| {r['first']:.0f} |"
            )
        ratios = before_after["ratios"]
        print(
            f"\nafter / before per pair: {', '.join(f'{x:.2f}' for x in ratios)} (median "
            f"{statistics.median(ratios):.2f}); target >= 1200 samples/s per core: before "
            f"{'met' if before_after['before']['median'] >= 1200 else 'not met'}, after "
            f"{'met' if before_after['after']['median'] >= 1200 else 'not met'}"
        )


if __name__ == "__main__":
    main()
