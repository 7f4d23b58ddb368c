"""A small TrainModule and deterministic data for the engine tests (imported by spawned DDP workers too)."""

from __future__ import annotations

import torch
from torch import nn

from r900ssl.engine.trainer import TrainModule


class Toy(TrainModule):
    """Noisy linear regression with dropout (uses the RNG) and an EMA twin updated in on_step_end."""

    def __init__(self, dropout: float = 0.2, nan_at: int | None = None, frozen_until: int = 0):
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(6, 16), nn.LayerNorm(16), nn.ReLU(), nn.Dropout(dropout), nn.Linear(16, 1)
        )
        self.register_buffer("ema", torch.zeros(1))
        self.nan_at = nan_at
        self.frozen_until = frozen_until
        self.calls: list[str] = []

    def training_step(self, batch, step):
        pred = self.net(batch["x"])
        loss = ((pred - batch["y"]) ** 2).mean()
        if self.nan_at is not None and step >= self.nan_at:
            loss = loss * float("nan")
        return {"loss": loss, "pred_mean": pred.mean()}

    def on_after_backward(self, step):
        if step < self.frozen_until:
            self.net[-1].weight.grad = None  # as DINO freezes its last layer early on

    def on_step_end(self, step, max_steps):
        self.ema.mul_(0.9).add_(0.1 * self.net[-1].weight.detach().mean())


def batch_at(position: int, batch_size: int = 8, rank: int = 0, world: int = 1) -> dict[str, torch.Tensor]:
    """Batch number ``position`` (independent of any global RNG); ranks get disjoint slices of it."""
    g = torch.Generator().manual_seed(1000 + position)
    x = torch.randn(batch_size, 6, generator=g)
    y = x[:, :1] * 2.0 - x[:, 1:2] + 0.1 * torch.randn(batch_size, 1, generator=g)
    n = batch_size // world
    return {"x": x[rank * n : (rank + 1) * n], "y": y[rank * n : (rank + 1) * n]}


class Source:
    """A resumable data factory: ``source(position)`` yields batches from ``position`` on."""

    def __init__(self, rank: int = 0, world: int = 1, hook=None, batch_size: int = 8):
        self.rank, self.world, self.hook, self.batch_size = rank, world, hook, batch_size

    def __call__(self, position: int):
        while True:
            if self.hook is not None:
                self.hook(position)
            yield batch_at(position, self.batch_size, self.rank, self.world)
            position += 1


def ddp_worker(rank: int, world: int, port: int, run_dir: str, out_dir: str) -> None:
    """One rank of the 2-process gloo test: train Toy on this rank's half of every batch."""
    import os

    from r900ssl.engine.trainer import Trainer, TrainerConfig

    os.environ.update(
        MASTER_ADDR="127.0.0.1",
        MASTER_PORT=str(port),
        RANK=str(rank),
        WORLD_SIZE=str(world),
        LOCAL_RANK=str(rank),
    )
    torch.set_num_threads(1)
    torch.manual_seed(0)
    module = Toy(dropout=0.0)
    cfg = TrainerConfig(
        max_steps=6,
        lr=0.05,
        optimizer="sgd",
        warmup_steps=0,
        log_every=2,
        ckpt_every=3,
        device="cpu",
        progress=False,
        seed=0,
    )
    Trainer(module, cfg, run_dir, Source(rank=rank, world=world)).fit()
    torch.save(module.state_dict(), f"{out_dir}/rank{rank}.pt")
    torch.distributed.destroy_process_group()
