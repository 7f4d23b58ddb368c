"""The benchmark's FLOP counting (bench/bench_pretrain.py): exact on modules whose FLOPs are known by hand,
attention included, and MoCo v3's step on a tiny ViT at the 8F of its formula."""

import importlib.util
from pathlib import Path

import pytest
import torch
import torch.nn.functional as F
from torch import nn

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_pretrain", ROOT / "bench/bench_pretrain.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class Linear(nn.Module):
    def __init__(self, d_in, d_out):
        super().__init__()
        self.fc = nn.Linear(d_in, d_out, bias=False)

    def training_step(self, batch, step):
        return {"loss": self.fc(batch["views"][0]).square().mean()}


def test_a_linear_training_step_counts_forward_plus_the_weight_gradient(bench):
    # forward 2*B*in*out, backward only the weight gradient (the input needs none): 4*in*out per sample
    flops = bench.step_flops(Linear(6, 5), [torch.randn(3, 6)])
    assert flops == 4 * 6 * 5


def test_attention_matmuls_are_counted(bench):
    q, k, v = (torch.randn(1, 2, 8, 4) for _ in range(3))  # batch, heads, tokens, head dim
    counted = bench.count_flops(lambda: F.scaled_dot_product_attention(q, k, v))
    assert counted == 2 * (2 * 2 * 8 * 8 * 4)  # q @ k^T and attn @ v, 2 FLOPs per multiply-add


def test_moco_v3_step_on_a_tiny_vit_is_about_eight_forwards(bench):
    from r900ssl.encoders import build_encoder
    from r900ssl.objectives import build_objective

    torch.manual_seed(0)
    encoder = build_encoder("vit_tiny", image_size=32)
    f = bench.forward_flops(build_encoder("vit_tiny", image_size=32).backbone, 32, torch.device("cpu"))
    objective = build_objective("moco_v3", encoder, hidden_dim=16, out_dim=8)
    counted = bench.step_flops(objective, [torch.randn(2, 3, 32, 32), torch.randn(2, 3, 32, 32)])
    formula, text = bench.formula_flops("moco_v3", {}, f, f)
    assert text == "8F" and abs(counted / formula - 1) < 0.03, (counted, formula)
    assert all(p.grad is None for p in objective.parameters())  # the count leaves no gradients behind


def test_peak_table_tells_h100_sxm_from_pcie_and_unknown_gpus_get_no_peak(bench, monkeypatch):
    cuda = torch.device("cuda", 0)
    monkeypatch.setattr(torch.cuda, "get_device_name", lambda device=None: "NVIDIA H100 PCIe")
    assert bench.peak_flops(cuda) == 756e12
    monkeypatch.setattr(torch.cuda, "get_device_name", lambda device=None: "NVIDIA H100 80GB HBM3")
    assert bench.peak_flops(cuda) == 989e12
    monkeypatch.setattr(torch.cuda, "get_device_name", lambda device=None: "NVIDIA RTX 9999")
    assert bench.peak_flops(cuda) is None and bench.peak_flops(cuda, 100.0) == 100e12


def test_view_bytes_of_each_recipe(bench):
    assert bench.view_bytes("moco_v3", {}, 224) == 2 * 3 * 224 * 224
    assert bench.view_bytes("dino", {"n_local": 8, "local_size": 96}, 224) == 3 * (2 * 224**2 + 8 * 96**2)
    assert bench.view_bytes("mae", {}, 224) == 3 * 224 * 224
