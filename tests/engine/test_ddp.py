import socket

import pytest
import torch
import torch.multiprocessing as mp

from r900ssl.engine.trainer import Trainer, TrainerConfig
from tests._helpers.toy_trainer import Source, Toy, ddp_worker


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_two_gloo_processes_equal_one_process_on_the_full_batch(tmp_path):
    mp.spawn(ddp_worker, args=(2, _free_port(), str(tmp_path / "ddp"), str(tmp_path)), nprocs=2, join=True)
    rank0 = torch.load(tmp_path / "rank0.pt", weights_only=True)
    rank1 = torch.load(tmp_path / "rank1.pt", weights_only=True)
    for key in rank0:
        assert torch.equal(rank0[key], rank1[key]), key

    torch.manual_seed(0)
    single = Toy(dropout=0.0)
    init = {k: v.clone() for k, v in single.state_dict().items()}
    cfg = TrainerConfig(
        max_steps=6, lr=0.05, optimizer="sgd", log_every=2, ckpt_every=3, device="cpu", progress=False, seed=0
    )
    Trainer(single, cfg, tmp_path / "single", Source()).fit()
    # DDP averages the two half-batch gradients = the full-batch mean gradient.
    for key, value in single.state_dict().items():
        assert torch.allclose(value, rank0[key], atol=1e-6), key
    assert not torch.equal(single.state_dict()["net.0.weight"], init["net.0.weight"])  # it did train

    state = torch.load(tmp_path / "ddp/checkpoints/last.pt", weights_only=True)
    assert state["world_size"] == 2 and len(state["rng"]) == 2 and state["step"] == 6
    rows = (tmp_path / "ddp/metrics.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in rows[1:]] == ["2", "4", "6"]  # rank 0 alone logs
