"""torch.distributed helpers that also work in a single process without ``init_process_group``.

MoCo v3 and DINO reference code refuses to run without torch.distributed; ours calls these helpers,
which fall back to the identity on one process, so the same objective code runs on one CPU and on
many GPUs.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from datetime import timedelta
from typing import Any

import torch
import torch.distributed as dist

from r900ssl.errors import DistSetupError


def is_dist() -> bool:
    return dist.is_available() and dist.is_initialized()


def world_size() -> int:
    return dist.get_world_size() if is_dist() else 1


def rank() -> int:
    return dist.get_rank() if is_dist() else 0


def is_main() -> bool:
    return rank() == 0


def local_rank() -> int:
    return int(os.environ.get("LOCAL_RANK", "0"))


def slurm_step_ranks(environ: Mapping[str, str]) -> dict[str, str] | None:
    """torchrun's ``env://`` variables for a process that is one task of an srun step of several tasks;
    None for any other process, which then runs alone.

    Only the step counts: ``SLURM_NTASKS`` describes the allocation, and a plain ``python`` in an sbatch
    script, a shell inside ``salloc -n 8`` or a child process of one task all see it without having any
    peers, so deriving ranks from it leaves them waiting for processes that never come. A process that
    torchrun (or anything else) already gave a ``RANK`` keeps it.
    """
    if "RANK" in environ or "SLURM_STEP_ID" not in environ or "SLURM_PROCID" not in environ:
        return None
    tasks = int(environ.get("SLURM_STEP_NUM_TASKS", "1"))
    if tasks <= 1:
        return None
    return {
        "RANK": environ["SLURM_PROCID"],
        "WORLD_SIZE": str(tasks),
        "LOCAL_RANK": environ.get("SLURM_LOCALID", "0"),
        "MASTER_ADDR": environ.get("MASTER_ADDR", environ.get("SLURM_LAUNCH_NODE_IPADDR", "127.0.0.1")),
        "MASTER_PORT": environ.get("MASTER_PORT", str(20000 + int(environ.get("SLURM_JOB_ID", "0")) % 40000)),
    }


def _export_slurm_env() -> None:
    """Inside an srun step of several tasks (and no torchrun), export torchrun's env:// variables."""
    ranks = slurm_step_ranks(os.environ)
    if ranks is None:
        return
    try:  # submitit reads the first node of the step's node list, which multi-node steps need as the master
        from submitit.helpers import TorchDistributedEnvironment

        TorchDistributedEnvironment().export(set_cuda_visible_devices=False)
        os.environ["WORLD_SIZE"] = ranks["WORLD_SIZE"]  # the step's tasks, not the allocation's
    except (ImportError, RuntimeError):  # plain srun without submitit: SLURM's own variables
        os.environ.update(ranks)


def launched_distributed() -> bool:
    """True when a launcher (torchrun, or an srun step of several tasks) started several processes for this run."""
    _export_slurm_env()
    return int(os.environ.get("WORLD_SIZE", "1")) > 1


def check_local_gpu(local: int, visible: int) -> None:
    """A rank's GPU is ``cuda:LOCAL_RANK``: refuse a node that shows fewer GPUs than its local ranks, rather
    than put two ranks on one GPU or fail inside ``set_device``."""
    if local >= visible:
        raise DistSetupError(
            f"LOCAL_RANK {local} but {visible} GPUs visible on {os.uname().nodename} (one process per GPU: "
            "ask SLURM for one task per GPU: --ntasks-per-node equal to --gpus-per-node)"
        )


def init_distributed(device: torch.device | str | None = None, timeout_s: float = 600.0) -> bool:
    """Join the process group torchrun describes in the environment (``env://``); idempotent.

    NCCL on CUDA, gloo on CPU. Returns whether the run is distributed. A rank waits ``timeout_s`` for
    the others (``trainer.dist_timeout_s``), then stops with one line that says how many joined.
    """
    if is_dist():
        return True
    if not launched_distributed():
        return False
    device = torch.device(device) if device is not None else None
    use_cuda = device.type == "cuda" if device is not None else torch.cuda.is_available()
    if use_cuda:
        check_local_gpu(local_rank(), torch.cuda.device_count())
        torch.cuda.set_device(local_rank())
    try:
        dist.init_process_group(
            backend="nccl" if use_cuda else "gloo", init_method="env://", timeout=timedelta(seconds=float(timeout_s))
        )
    except dist.DistError as err:
        detail = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise DistSetupError(
            f"rank {os.environ.get('RANK')} of WORLD_SIZE={os.environ.get('WORLD_SIZE')} gave up on the other ranks "
            f"at {os.environ.get('MASTER_ADDR')}:{os.environ.get('MASTER_PORT')} after {float(timeout_s):g} s "
            f"(trainer.dist_timeout_s): {detail}"
        ) from err
    return True


def all_gather_object(obj: Any) -> list[Any]:
    """``[obj of rank 0, obj of rank 1, ...]``; ``[obj]`` on one process."""
    if world_size() == 1:
        return [obj]
    out: list[Any] = [None] * world_size()
    dist.all_gather_object(out, obj)
    return out


def broadcast_object(obj: Any, src: int = 0) -> Any:
    """Rank ``src``'s ``obj`` on every rank (itself on one process)."""
    if world_size() == 1:
        return obj
    box = [obj]
    dist.broadcast_object_list(box, src=src)
    return box[0]


def barrier() -> None:
    if is_dist():
        dist.barrier()


class _GatherWithGrad(torch.autograd.Function):
    """all_gather whose backward sends each rank the gradient of its own slice (summed over ranks)."""

    @staticmethod
    def forward(ctx, x: torch.Tensor) -> torch.Tensor:  # type: ignore[override]
        out = [torch.empty_like(x) for _ in range(world_size())]
        dist.all_gather(out, x.contiguous())
        return torch.cat(out, dim=0)

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:  # type: ignore[override]
        grad = grad.contiguous()
        dist.all_reduce(grad)
        n = grad.shape[0] // world_size()
        return grad[rank() * n : (rank() + 1) * n]


def gather_with_grad(x: torch.Tensor) -> torch.Tensor:
    """Concatenate ``x`` from all ranks along dim 0, keeping the gradient path to the local slice."""
    if world_size() == 1:
        return x
    return _GatherWithGrad.apply(x)


@torch.no_grad()
def gather_no_grad(x: torch.Tensor) -> torch.Tensor:
    if world_size() == 1:
        return x
    out = [torch.empty_like(x) for _ in range(world_size())]
    dist.all_gather(out, x.contiguous())
    return torch.cat(out, dim=0)


@torch.no_grad()
def all_reduce_mean(x: torch.Tensor) -> torch.Tensor:
    """Mean of ``x`` over ranks (in place on multi-process runs); identity on one process."""
    if world_size() == 1:
        return x
    dist.all_reduce(x)
    x /= world_size()
    return x
