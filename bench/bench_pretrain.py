"""Pre-training benchmark: training images/s of each objective on one encoder, through
the toolkit (``r900ssl.engine.Trainer`` + ``r900ssl.objectives``) and through a plain reference loop
written inline below (timm model + the textbook loss + ``torch.optim``, no r900ssl), side by side.

    .venv/bin/python bench/bench_pretrain.py                       # CPU: vit_tiny, 64 px, ~2 min quiet
    .venv/bin/python bench/bench_pretrain.py --encoder resnet_tiny --objectives moco_v3 dino
    python bench/bench_pretrain.py --device cuda --encoder vit_small --batch-size 256 --precision bf16 \
        --compile --full-heads                                      # GPU: MFU column

Columns, per objective:
  reference      plain loop on pre-made normalised views (in memory)
  toolkit        Trainer + objective on the same views: the overhead ratio toolkit / reference (target >= 0.95)
  +augment       Trainer with the objective's batch augmentation (r900ssl.data.views) on the device
  +shards        Trainer on frames decoded from webdataset shards by r900ssl.data.loader (loader stalls show)
Rates are images (samples, each with all its views) per second of wall time and per second of this
process's CPU time ("cpu" columns: fairer on a shared machine; the loader's worker processes are not in
them). Reference and toolkit alternate in rounds and the median round is reported.

MFU (CUDA only) = F x multiplier x images/s / peak, F = the backbone's forward FLOPs per image (timm GMACs
x 2, counted with torch.utils.flop_counter), multiplier: MoCo v3 8 (2 views x (fwd + bwd = 3F) + 2 momentum
forwards), DINO 8 for the 2 global crops + 3 x (local FLOPs / F) per local crop, MAE 3 x (1 - mask ratio)
(the encoder only; the decoder is not counted). Peak: bf16 dense tensor-core FLOP/s of the GPU model.
"""

from __future__ import annotations

import argparse
import copy
import math
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

PEAK_BF16 = {"H100": 989e12, "H200": 989e12, "A100": 312e12, "L40S": 362e12, "A10": 125e12, "V100": 125e12}
SMOKE_HEADS = {
    "moco_v3": {"hidden_dim": 64, "out_dim": 32},
    "dino": {"out_dim": 64, "hidden_dim": 64, "bottleneck_dim": 16},
    "mae": {"decoder_dim": 32, "decoder_depth": 1, "decoder_heads": 4},
}


# ------------------------------------------------------------------------------------------------
# Reference loops: timm + the textbook losses, no r900ssl (MoCo v3, DINO and MAE reference code, condensed)


def mlp(num_layers, in_dim, hidden, out_dim, last_bn=True):
    """MoCo v3 ``_build_mlp``."""
    layers = []
    for i in range(num_layers):
        d1 = in_dim if i == 0 else hidden
        d2 = out_dim if i == num_layers - 1 else hidden
        layers.append(nn.Linear(d1, d2, bias=False))
        if i < num_layers - 1:
            layers += [nn.BatchNorm1d(d2), nn.ReLU(inplace=True)]
        elif last_bn:
            layers.append(nn.BatchNorm1d(d2, affine=False))
    return nn.Sequential(*layers)


class RefMoCo(nn.Module):
    def __init__(self, backbone, vit, hidden, out, tau=None, m=0.99):
        super().__init__()
        dim = backbone.num_features
        self.base = nn.Sequential(backbone, mlp(3 if vit else 2, dim, hidden, out))
        self.predictor = mlp(2, out, hidden, out, last_bn=vit)
        self.momentum_encoder = copy.deepcopy(self.base)
        for p in self.momentum_encoder.parameters():
            p.requires_grad = False
        self.tau = tau if tau is not None else (0.2 if vit else 1.0)
        self.m = m
        if vit:  # MoCo v3 ViT: random frozen patch projection and fixed position embedding (stop-grad-conv1)
            backbone.patch_embed.requires_grad_(False)
            backbone.pos_embed.requires_grad_(False)

    def contrastive(self, q, k):
        q, k = F.normalize(q, dim=1), F.normalize(k, dim=1)
        logits = q @ k.t() / self.tau
        labels = torch.arange(len(q), device=q.device)
        return F.cross_entropy(logits, labels) * 2 * self.tau

    def loss(self, views):
        x1, x2 = views
        q1, q2 = self.predictor(self.base(x1)), self.predictor(self.base(x2))
        with torch.no_grad():
            k1, k2 = self.momentum_encoder(x1), self.momentum_encoder(x2)
        return self.contrastive(q1, k2) + self.contrastive(q2, k1)

    @torch.no_grad()
    def after_step(self):
        for pm, pb in zip(self.momentum_encoder.parameters(), self.base.parameters()):
            pm.mul_(self.m).add_(pb.detach(), alpha=1 - self.m)


class RefDINOHead(nn.Module):
    def __init__(self, in_dim, out_dim, hidden, bottleneck):
        super().__init__()
        self.mlp = nn.Sequential(
            nn.Linear(in_dim, hidden),
            nn.GELU(),
            nn.Linear(hidden, hidden),
            nn.GELU(),
            nn.Linear(hidden, bottleneck),
        )
        self.last_layer = nn.utils.parametrizations.weight_norm(nn.Linear(bottleneck, out_dim, bias=False))
        self.last_layer.parametrizations.weight.original0.data.fill_(1)
        self.last_layer.parametrizations.weight.original0.requires_grad = False

    def forward(self, x):
        return self.last_layer(F.normalize(self.mlp(x), dim=-1))


class RefDINO(nn.Module):
    def __init__(self, backbone, out_dim, hidden, bottleneck, m=0.996):
        super().__init__()
        self.student = nn.ModuleDict(
            {"b": backbone, "h": RefDINOHead(backbone.num_features, out_dim, hidden, bottleneck)}
        )
        self.teacher = copy.deepcopy(self.student)
        for p in self.teacher.parameters():
            p.requires_grad = False
        self.register_buffer("center", torch.zeros(1, out_dim))
        self.m = m

    def run(self, net, crops):
        feats = []
        for size in sorted({c.shape[-1] for c in crops}, reverse=True):  # one forward per crop size
            feats.append(net["b"](torch.cat([c for c in crops if c.shape[-1] == size])))
        return net["h"](torch.cat(feats))

    def loss(self, crops):
        n = crops[0].shape[0]
        s = (self.run(self.student, crops) / 0.1).chunk(len(crops))
        with torch.no_grad():
            t_out = self.run(self.teacher, crops[:2])
            t = F.softmax((t_out - self.center) / 0.04, dim=-1).chunk(2)
        total, terms = 0.0, 0
        for i, ti in enumerate(t):
            for j, sj in enumerate(s):
                if i != j:
                    total = total + torch.sum(-ti * F.log_softmax(sj, dim=-1), dim=-1).mean()
                    terms += 1
        self._t_out = t_out
        assert n > 0
        return total / terms

    @torch.no_grad()
    def after_step(self):
        self.center.mul_(0.9).add_(self._t_out.mean(0, keepdim=True), alpha=0.1)
        for pt, ps in zip(self.teacher.parameters(), self.student.parameters()):
            pt.mul_(self.m).add_(ps.detach(), alpha=1 - self.m)


class RefMAE(nn.Module):
    def __init__(self, backbone, dec_dim, dec_depth, dec_heads, mask_ratio=0.75):
        super().__init__()
        from timm.models.vision_transformer import Block

        self.vit = backbone
        backbone.pos_embed.requires_grad_(False)  # MAE: fixed sin-cos position embedding
        d = backbone.embed_dim
        p = backbone.patch_embed.patch_size[0]
        n = backbone.patch_embed.num_patches
        self.p, self.mask_ratio = p, mask_ratio
        self.decoder_embed = nn.Linear(d, dec_dim)
        self.mask_token = nn.Parameter(torch.zeros(1, 1, dec_dim))
        self.decoder_pos = nn.Parameter(torch.zeros(1, n + 1, dec_dim), requires_grad=False)
        self.blocks = nn.ModuleList([Block(dec_dim, dec_heads, 4.0, qkv_bias=True) for _ in range(dec_depth)])
        self.norm = nn.LayerNorm(dec_dim)
        self.pred = nn.Linear(dec_dim, p * p * 3)

    def loss(self, views):
        (x,) = views
        vit, B = self.vit, x.shape[0]
        tokens = vit.patch_embed(x) + vit.pos_embed[:, 1:]
        n = tokens.shape[1]
        keep = int(n * (1 - self.mask_ratio))
        ids_shuffle = torch.argsort(torch.rand(B, n, device=x.device), dim=1)
        ids_restore = torch.argsort(ids_shuffle, dim=1)
        visible = torch.gather(tokens, 1, ids_shuffle[:, :keep, None].expand(-1, -1, tokens.shape[-1]))
        cls = (vit.cls_token + vit.pos_embed[:, :1]).expand(B, -1, -1)
        h = vit.norm(vit.blocks(torch.cat([cls, visible], 1)))
        h = self.decoder_embed(h)
        masked = self.mask_token.expand(B, n - keep, -1)
        full = torch.gather(
            torch.cat([h[:, 1:], masked], 1), 1, ids_restore[..., None].expand(-1, -1, h.shape[-1])
        )
        h = torch.cat([h[:, :1], full], 1) + self.decoder_pos
        for blk in self.blocks:
            h = blk(h)
        pred = self.pred(self.norm(h))[:, 1:]
        g = x.shape[-1] // self.p
        target = x.reshape(B, 3, g, self.p, g, self.p).permute(0, 2, 4, 3, 5, 1).reshape(B, g * g, -1)
        target = (target - target.mean(-1, keepdim=True)) / (target.var(-1, keepdim=True) + 1e-6) ** 0.5
        mask = torch.ones(B, n, device=x.device)
        mask[:, :keep] = 0
        mask = torch.gather(mask, 1, ids_restore)
        return ((((pred - target) ** 2).mean(-1)) * mask).sum() / mask.sum()

    def after_step(self):
        pass


def reference_model(objective: str, timm_name: str, timm_kwargs: dict, heads: dict, vit: bool):
    import timm

    if objective == "dino" and vit:
        timm_kwargs = dict(timm_kwargs, dynamic_img_size=True)
    backbone = timm.create_model(timm_name, pretrained=False, num_classes=0, **timm_kwargs)
    if objective == "moco_v3":
        return RefMoCo(backbone, vit, heads["hidden_dim"], heads["out_dim"])
    if objective == "dino":
        return RefDINO(backbone, heads["out_dim"], heads["hidden_dim"], heads["bottleneck_dim"])
    return RefMAE(backbone, heads["decoder_dim"], heads["decoder_depth"], heads["decoder_heads"])


def reference_rate(model, batches, steps, warmup, device, precision, lr=1e-4):
    """Images/s (wall, cpu) of the plain loop: AdamW, zero_grad / forward / backward / step / EMA."""
    model = model.to(device).train()
    params = [p for p in model.parameters() if p.requires_grad]
    decay = [p for p in params if p.ndim > 1]
    no_decay = [p for p in params if p.ndim <= 1]
    opt = torch.optim.AdamW(
        [{"params": decay, "weight_decay": 0.05}, {"params": no_decay, "weight_decay": 0.0}], lr=lr
    )
    autocast = torch.autocast(device.type, dtype=torch.bfloat16, enabled=precision == "bf16")
    marks = []
    for i in range(warmup + steps):
        if i == warmup:
            _sync(device)
            marks.append((time.perf_counter(), time.process_time()))
        views = [v.to(device, non_blocking=True) for v in batches[i % len(batches)]]
        with autocast:
            loss = model.loss(views)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        model.after_step()
    _sync(device)
    marks.append((time.perf_counter(), time.process_time()))
    n = batches[0][0].shape[0] * steps
    return n / (marks[1][0] - marks[0][0]), n / max(marks[1][1] - marks[0][1], 1e-9)


def _sync(device):
    if device.type == "cuda":
        torch.cuda.synchronize()


# ------------------------------------------------------------------------------------------------
# Toolkit


def toolkit_rate(
    objective_name,
    encoder_name,
    enc_kwargs,
    heads,
    data,
    steps,
    warmup,
    device,
    precision,
    compile_,
    batch_transform=None,
    lr=1e-4,
):
    from r900ssl.encoders import build_encoder
    from r900ssl.engine.trainer import Trainer, TrainerConfig
    from r900ssl.objectives import build_objective

    torch.manual_seed(0)
    objective = build_objective(objective_name, build_encoder(encoder_name, **enc_kwargs), **heads)
    marks = []

    def on_log(step, metrics):
        _sync(device)
        marks.append((time.perf_counter(), time.process_time(), step))

    cfg = TrainerConfig(
        max_steps=warmup + steps,
        optimizer="adamw",
        lr=lr,
        weight_decay=0.05,
        log_every=math.gcd(warmup, steps),
        ckpt_every=10**9,
        device=device.type,
        precision=precision,
        compile=compile_,
        progress=False,
        resume=False,
    )
    with tempfile.TemporaryDirectory() as run_dir:
        trainer = Trainer(objective, cfg, run_dir, data, batch_transform=batch_transform, on_log=on_log)
        trainer.logger.log = lambda *a, **k: None  # no files in the timed loop of a benchmark
        trainer.fit()
    first = next(m for m in marks if m[2] == warmup)
    last = marks[-1]
    n = _batch_images(data) * steps
    # the trainer's own data-wait fraction of the last log window (time blocked in next(data) / step time)
    return n / (last[0] - first[0]), n / max(last[1] - first[1], 1e-9), trainer.last_metrics.get("data_wait")


def _batch_images(data):
    return data.batch_size


class CycleBatches:
    """Pre-made batches in memory, cycled (no decoding, no augmentation)."""

    def __init__(self, batches):
        self.batches = batches
        self.batch_size = batches[0]["views"][0].shape[0]

    def __call__(self, position):
        while True:
            yield self.batches[position % len(self.batches)]
            position += 1


class ShardBatches:
    def __init__(self, loader, batch_size):
        self.loader, self.batch_size = loader, batch_size

    def __call__(self, position):
        self.loader.set_epoch(position)
        return iter(self.loader)


def make_shards(folder: Path, frames: int, size: int) -> str:
    from r900ssl.data.shards import ShardWriter, write_index
    from r900ssl.data.synthetic import square_frames

    images, _ = square_frames(frames, size=size, grid=4, seed=0)
    with ShardWriter(folder, frames_per_shard=max(1, frames // 4)) as writer:
        for i, img in enumerate(images):
            writer.add(img, {"source": "bench", "episode": 0, "frame": i})
    write_index(folder, writer.shards)
    return str(folder)


# ------------------------------------------------------------------------------------------------
# FLOPs / MFU


def forward_flops(backbone: nn.Module, size: int, device) -> float:
    from torch.utils.flop_counter import FlopCounterMode

    x = torch.zeros(1, 3, size, size, device=device)
    backbone.eval()  # BatchNorm needs eval mode for a batch of one
    with torch.no_grad(), FlopCounterMode(display=False) as counter:
        backbone(x)
    return float(counter.get_total_flops())


def multiplier(objective, views_cfg, f_global, f_local, mask_ratio=0.75):
    if objective == "moco_v3":
        return 8.0
    if objective == "dino":
        return 8.0 + 3.0 * views_cfg.get("n_local", 8) * (f_local / f_global)
    return 3.0 * (1.0 - mask_ratio)


def peak_flops(device) -> float | None:
    if device.type != "cuda":
        return None
    name = torch.cuda.get_device_name(device)
    return next((v for k, v in PEAK_BF16.items() if k in name), None)


# ------------------------------------------------------------------------------------------------


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "--encoder", default="vit_tiny", help="r900ssl encoder name (vit_tiny | resnet_tiny | vit_small ...)"
    )
    ap.add_argument("--objectives", nargs="+", default=["moco_v3", "dino", "mae"])
    ap.add_argument("--batch-size", type=int, default=16)
    ap.add_argument("--steps", type=int, default=4, help="timed steps per round")
    ap.add_argument("--warmup", type=int, default=2, help="untimed steps before each timing")
    ap.add_argument("--rounds", type=int, default=3, help="alternating reference/toolkit rounds (median)")
    ap.add_argument("--image-size", type=int, default=None, help="default: the encoder's")
    ap.add_argument("--n-local", type=int, default=2, help="DINO local crops")
    ap.add_argument(
        "--local-size", type=int, default=None, help="DINO local crop px (default: image_size / 2)"
    )
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--precision", default="fp32", choices=["fp32", "bf16"])
    ap.add_argument(
        "--compile", action="store_true", help="torch.compile the toolkit step (and nothing in the reference)"
    )
    ap.add_argument(
        "--full-heads", action="store_true", help="the papers' head sizes (default on CPU: smoke sizes)"
    )
    ap.add_argument("--workers", type=int, default=0, help="loader workers for the shard column")
    ap.add_argument("--no-shards", action="store_true", help="skip the shard column")
    args = ap.parse_args(argv)
    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))

    from r900ssl.data.loader import make_frame_loader
    from r900ssl.data.views import build_views
    from r900ssl.encoders import build_encoder

    device = torch.device(args.device)
    enc_kwargs = {"image_size": args.image_size} if args.image_size else {}
    probe = build_encoder(args.encoder, **enc_kwargs).to(device)
    size = probe.image_size
    local = args.local_size or max(
        probe.patch_size or 8, (size // 2) // (probe.patch_size or 1) * (probe.patch_size or 1)
    )
    f_global = forward_flops(probe.backbone, size, device)
    f_local = forward_flops(build_encoder(args.encoder, image_size=local).backbone.to(device), local, device)
    peak = peak_flops(device)
    print(
        f"# bench_pretrain: encoder {args.encoder} ({size} px, {f_global / 1e9:.3f} GFLOPs/img fwd), batch {args.batch_size},"
        f" {args.steps} timed steps x {args.rounds} rounds, device {device}"
        f" ({torch.cuda.get_device_name(device) if device.type == 'cuda' else platform.processor() or platform.machine()}),"
        f" {args.precision}{', compile' if args.compile else ''}, torch {torch.__version__}, threads {torch.get_num_threads()}"
    )
    print("# the machine may be shared: compare columns of one run, not runs with each other")
    header = f"{'objective':<9} {'reference':>10} {'toolkit':>9} {'ratio':>6} {'ratio(cpu)':>10} {'+augment':>9} {'+shards':>9} {'data_wait':>9} {'MFU':>6}"
    print(header)
    print("-" * len(header))
    shard_dir = None
    tmp = tempfile.TemporaryDirectory()
    if not args.no_shards:
        shard_dir = make_shards(Path(tmp.name) / "shards", 256, max(size * 2, 64))
    for objective in args.objectives:
        if objective == "mae" and not probe.is_vit:
            print(f"{objective:<9} {'(MAE needs a ViT encoder)':>40}")
            continue
        heads = {} if args.full_heads else dict(SMOKE_HEADS[objective])
        views_cfg = {"n_local": args.n_local, "local_size": local} if objective == "dino" else {}
        cpu_tf, augment = build_views(objective, image_size=size, seed=0, **views_cfg)
        # Pre-made views: what the CPU part + batch augmentation would produce, made once.
        frames = np.random.default_rng(0).integers(
            0, 256, (args.batch_size * 2, size * 2, size * 2, 3), dtype=np.uint8
        )
        uint8_batches = []
        for b in range(2):
            per_image = [cpu_tf(f) for f in frames[b * args.batch_size : (b + 1) * args.batch_size]]
            per_image = [v if isinstance(v, (tuple, list)) else (v,) for v in per_image]
            uint8_batches.append([torch.stack([v[j] for v in per_image]) for j in range(len(per_image[0]))])
        float_batches = [augment([v.clone() for v in views]) for views in uint8_batches]
        ref_model_args = (
            objective,
            probe.timm_name,
            probe.timm_kwargs,
            heads or _full_heads(objective),
            probe.is_vit,
        )
        ref_rates, tk_rates = [], []
        for _ in range(args.rounds):
            torch.manual_seed(0)
            ref_rates.append(
                reference_rate(
                    reference_model(*ref_model_args),
                    float_batches,
                    args.steps,
                    args.warmup,
                    device,
                    args.precision,
                )
            )
            tk_rates.append(
                toolkit_rate(
                    objective,
                    args.encoder,
                    enc_kwargs,
                    heads,
                    CycleBatches([{"views": v} for v in float_batches]),
                    args.steps,
                    args.warmup,
                    device,
                    args.precision,
                    args.compile,
                )[:2]
            )
        ref_wall = statistics.median(r[0] for r in ref_rates)
        ref_cpu = statistics.median(r[1] for r in ref_rates)
        tk_wall = statistics.median(r[0] for r in tk_rates)
        tk_cpu = statistics.median(r[1] for r in tk_rates)
        aug_wall = toolkit_rate(
            objective,
            args.encoder,
            enc_kwargs,
            heads,
            CycleBatches([{"views": v} for v in uint8_batches]),
            args.steps,
            args.warmup,
            device,
            args.precision,
            args.compile,
            batch_transform=augment,
        )[0]
        shard_wall, wait = float("nan"), float("nan")
        if shard_dir is not None:
            loader = make_frame_loader(
                shard_dir,
                cpu_tf,
                args.batch_size,
                shuffle=64,
                num_workers=args.workers,
                resampled=True,
                seed=0,
                drop_last=True,
                pin_memory=device.type == "cuda",
            )
            shard_wall, _, wait = toolkit_rate(
                objective,
                args.encoder,
                enc_kwargs,
                heads,
                ShardBatches(loader, args.batch_size),
                args.steps,
                args.warmup,
                device,
                args.precision,
                args.compile,
                batch_transform=augment,
            )
        mfu = "n/a"
        if peak:
            mfu = f"{f_global * multiplier(objective, views_cfg, f_global, f_local) * tk_wall / peak:.1%}"
        print(
            f"{objective:<9} {ref_wall:>10.1f} {tk_wall:>9.1f} {tk_wall / ref_wall:>6.2f} {tk_cpu / ref_cpu:>10.2f}"
            f" {aug_wall:>9.1f} {shard_wall:>9.1f} {wait:>9.2f} {mfu:>6}"
        )
        sys.stdout.flush()
    tmp.cleanup()
    print(
        "# images/s (wall). ratio = toolkit / reference; ratio(cpu) from process CPU time."
        " data_wait: the trainer's fraction of step time spent waiting for the shard loader."
    )
    return 0


def _full_heads(objective):
    return {
        "moco_v3": {"hidden_dim": 4096, "out_dim": 256},
        "dino": {"out_dim": 65536, "hidden_dim": 2048, "bottleneck_dim": 256},
        "mae": {"decoder_dim": 512, "decoder_depth": 8, "decoder_heads": 16},
    }[objective]


if __name__ == "__main__":
    sys.exit(main())
