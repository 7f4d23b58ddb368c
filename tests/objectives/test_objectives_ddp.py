"""Two CPU processes (gloo) give the same losses, gradients, centre and weights as one process on the
concatenated batch: negatives are gathered across ranks, the DINO centre is all-reduced, and the
teacher / momentum updates read the module inside DistributedDataParallel."""

import pytest
import torch
import torch.multiprocessing as mp

from r900ssl.objectives.losses import infonce_loss, update_center
from tests._helpers.objectives_ddp import B, dino_batch, dino_step, global_tensors, run, tiny_dino

# Two spawned gloo ranks (the module fixture) for every test here.
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def ranks(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ddp")
    # fork: the workers inherit the imported torch/timm instead of importing them again (CPU only, no CUDA)
    mp.start_processes(run, args=(2, str(tmp / "init"), str(tmp)), nprocs=2, join=True, start_method="fork")
    return [torch.load(tmp / f"rank{r}.pt", weights_only=True) for r in range(2)]


def test_gathered_infonce_equals_single_process_on_the_concatenated_batch(ranks):
    t = global_tensors()
    q = t["q"].clone().requires_grad_()
    single = infonce_loss(q, t["k"], 0.2)
    single.backward()
    # the global loss is the mean of the rank losses; each rank's query gradient is world_size times
    # the global-loss gradient of its rows (DDP then averages parameter gradients over ranks)
    assert float((ranks[0]["infonce"] + ranks[1]["infonce"]) / 2) == pytest.approx(single.item(), rel=1e-6)
    for r in range(2):
        assert torch.allclose(ranks[r]["q_grad"], 2 * q.grad[r * B : (r + 1) * B], atol=1e-6)


def test_gather_with_grad_sends_key_gradients_back_to_their_rank(ranks):
    t = global_tensors()
    q, k = t["q"].clone().requires_grad_(), t["k"].clone().requires_grad_()
    infonce_loss(q, k, 0.2).backward()
    for r in range(2):
        rows = slice(r * B, (r + 1) * B)
        assert torch.allclose(ranks[r]["q_grad_k"], 2 * q.grad[rows], atol=1e-6)
        assert torch.allclose(ranks[r]["k_grad_k"], 2 * k.grad[rows], atol=1e-6)


def test_dino_center_equals_single_process_center(ranks):
    t = global_tensors()
    single = update_center(t["center"], t["teacher"], 0.9)
    assert torch.allclose(ranks[0]["center"], single, atol=1e-6)
    assert torch.allclose(ranks[1]["center"], single, atol=1e-6)


def test_ddp_dino_step_equals_single_process_step(ranks):
    single = dino_step(tiny_dino(), dino_batch(global_tensors(), slice(0, 2 * B)))
    a, b = ranks[0]["dino"], ranks[1]["dino"]
    assert float((a["loss"] + b["loss"]) / 2) == pytest.approx(float(single["loss"]), rel=1e-5)
    for key in ("center", "student", "teacher"):
        assert torch.allclose(a[key], single[key], atol=1e-5), key
        assert torch.allclose(b[key], single[key], atol=1e-5), key


def test_ddp_moco_keeps_momentum_encoders_identical(ranks):
    assert torch.isfinite(ranks[0]["moco_loss"]) and torch.isfinite(ranks[1]["moco_loss"])
    assert torch.equal(ranks[0]["moco_momentum_encoder"], ranks[1]["moco_momentum_encoder"])
