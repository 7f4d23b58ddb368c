"""The body of one rank of tests/objectives/test_objectives_ddp.py (a module of its own so that spawn can import it)."""

import os

import torch
import torch.distributed as tdist

from r900ssl.encoders import build_encoder
from r900ssl.objectives import build_objective
from r900ssl.objectives.base import unwrap
from r900ssl.objectives.losses import infonce_loss, update_center

B, D, K = 4, 8, 16  # per-rank batch, feature and centre dimensions
DINO_SIZE = {"hidden_dim": 32, "bottleneck_dim": 16, "out_dim": 32, "freeze_last_layer_steps": 0}
MOCO_SIZE = {"hidden_dim": 32, "out_dim": 16}


def global_tensors():
    """Tensors of the whole 2-rank batch; rank r uses rows r*B:(r+1)*B."""
    g = torch.Generator().manual_seed(0)
    return {
        "q": torch.randn(2 * B, D, generator=g),
        "k": torch.randn(2 * B, D, generator=g),
        "teacher": torch.randn(2, 2 * B, K, generator=g),
        "center": torch.randn(1, K, generator=g),
        "globals": torch.randn(2, 2 * B, 3, 32, 32, generator=g),
        "locals": torch.randn(2, 2 * B, 3, 16, 16, generator=g),
    }


def dino_batch(t, rows):
    return {"views": [v[rows] for v in t["globals"]] + [v[rows] for v in t["locals"]]}


def tiny_dino():
    torch.manual_seed(0)
    return build_objective("dino", build_encoder("vit_tiny", image_size=32), **DINO_SIZE)


def dino_step(module, batch):
    """One DINO iteration as the trainer runs it: forward, backward, hooks, SGD."""
    inner = unwrap(module)
    opt = torch.optim.SGD([p for p in inner.parameters() if p.requires_grad], lr=0.1)
    loss = module(batch, 0)["loss"]
    loss.backward()
    inner.on_after_backward(0)
    opt.step()
    inner.on_step_end(0, 10)
    flat = lambda ms: torch.cat([p.detach().flatten() for m in ms for p in m.parameters()])
    return {
        "loss": loss.detach(),
        "center": inner.center.clone(),
        "student": flat([inner.encoder, inner.head]),
        "teacher": flat([inner.teacher_encoder, inner.teacher_head]),
    }


def run(rank, world, init_file, out_dir):
    torch.set_num_threads(1)
    os.environ["OMP_NUM_THREADS"] = "1"
    tdist.init_process_group("gloo", init_method=f"file://{init_file}", rank=rank, world_size=world)
    try:
        t = global_tensors()
        rows = slice(rank * B, (rank + 1) * B)
        res = {}

        # InfoNCE with momentum keys (no grad): negatives gathered from every rank
        q = t["q"][rows].clone().requires_grad_()
        loss = infonce_loss(q, t["k"][rows].clone(), 0.2)
        loss.backward()
        res["infonce"], res["q_grad"] = loss.detach(), q.grad

        # InfoNCE with keys that carry gradient (gather_with_grad)
        q = t["q"][rows].clone().requires_grad_()
        k = t["k"][rows].clone().requires_grad_()
        infonce_loss(q, k, 0.2).backward()
        res["q_grad_k"], res["k_grad_k"] = q.grad, k.grad

        # DINO centre
        res["center"] = update_center(t["center"], t["teacher"][:, rows], 0.9)

        # A whole DINO step through DistributedDataParallel
        ddp = torch.nn.parallel.DistributedDataParallel(tiny_dino())
        res["dino"] = dino_step(ddp, dino_batch(t, rows))

        # MoCo v3 through DDP: replicas and their momentum encoders stay identical
        torch.manual_seed(0)
        moco = build_objective("moco_v3", build_encoder("vit_tiny", image_size=32), **MOCO_SIZE)
        ddp = torch.nn.parallel.DistributedDataParallel(moco)
        opt = torch.optim.SGD([p for p in moco.parameters() if p.requires_grad], lr=0.1)
        for step in range(2):
            x = t["globals"][0][rows]
            opt.zero_grad()
            loss = ddp({"views": [x, x.flip(-1)]}, step)["loss"]
            loss.backward()
            opt.step()
            unwrap(ddp).on_step_end(step, 10)
        res["moco_loss"] = loss.detach()
        res["moco_momentum_encoder"] = torch.cat([p.flatten() for p in moco.momentum_encoder.parameters()])
        torch.save(res, os.path.join(out_dir, f"rank{rank}.pt"))
    finally:
        tdist.destroy_process_group()
