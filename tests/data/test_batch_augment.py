"""The batch augmentation is sync-free and equals the boolean-mask implementation it replaced."""

import math

import pytest
import torch
from torch.utils._python_dispatch import TorchDispatchMode

from r900ssl.data.views import BatchAugment, ColorAugment, _gray, adjust_hue, build_views, gaussian_blur


def _blend(a, b, ratio):
    return (ratio * a + (1 - ratio) * b).clamp_(0, 1)


def reference_augment(x, p, scale, aug, mean, std):
    """The previous ``BatchAugment._augment``, transcribed: boolean-mask gathers of the samples that take
    each operation (each a host synchronisation on a GPU), with the same drawn parameters ``p``."""
    x = x.float().mul_(scale) if scale != 1.0 else x.float().clone()
    jit, order = p["jitter"], p["order"]
    if bool(jit.any()):
        ops = ("brightness", "contrast", "saturation", "hue")
        for step in range(4):
            for op_index, op in enumerate(ops):
                sel = (order[:, step] == op_index) & jit
                if not bool(sel.any()):
                    continue
                xs, fs = x[sel], p[op][sel].view(-1, 1, 1, 1)
                if op == "brightness":
                    xs = (xs * fs).clamp_(0, 1)
                elif op == "contrast":
                    xs = _blend(xs, _gray(xs).mean(dim=(1, 2, 3), keepdim=True), fs)
                elif op == "saturation":
                    xs = _blend(xs, _gray(xs), fs)
                else:
                    xs = adjust_hue(xs, fs.view(-1))
                x[sel] = xs
    if bool(p["gray"].any()):
        g = p["gray"]
        x[g] = _gray(x[g]).expand(-1, 3, -1, -1)
    if bool(p["blur"].any()):
        b = p["blur"]
        radius = max(1, math.ceil(3.0 * aug.blur_sigma[1]))
        x[b] = gaussian_blur(x[b], p["sigma"][b], radius)
    if bool(p["solarize"].any()):
        s = p["solarize"]
        xs = x[s]
        x[s] = torch.where(xs >= 128 / 255, 1.0 - xs, xs)
    return x.sub_(mean).div_(std)


MOCO_1 = ColorAugment(blur_p=1.0, solarize_p=0.0)
MOCO_2 = ColorAugment(blur_p=0.1, solarize_p=0.2)
EVERYTHING_HALF = ColorAugment(jitter_p=0.9, grayscale_p=0.5, blur_p=0.5, solarize_p=0.5)


@pytest.mark.parametrize("aug", [MOCO_1, MOCO_2, EVERYTHING_HALF], ids=["moco1", "moco2", "half"])
@pytest.mark.parametrize("dtype", [torch.uint8, torch.float32])
def test_new_augmentation_equals_the_boolean_mask_one_on_the_same_parameters(aug, dtype):
    batch = BatchAugment([aug], seed=0)
    g = torch.Generator().manual_seed(1)
    x = torch.randint(0, 256, (24, 3, 20, 20), dtype=torch.uint8, generator=g)
    x = x if dtype == torch.uint8 else x.float() / 255
    scale = 1 / 255 if dtype == torch.uint8 else 1.0
    for _ in range(3):  # three draws: every operation is taken by some samples and skipped by others
        p = batch.draw(x.shape[0], aug)
        assert p["jitter"].any() and not p["jitter"].all()
        new = batch._augment(x, batch.pack(p), scale, aug)
        old = reference_augment(x, p, scale, aug, batch.mean, batch.std)
        torch.testing.assert_close(new, old, atol=2e-6, rtol=0)


def test_samples_without_jitter_are_exactly_unchanged_by_the_jitter_steps():
    off = ColorAugment(jitter_p=0.5, grayscale_p=0.0, blur_p=0.0, solarize_p=0.0)
    batch = BatchAugment([off], mean=(0, 0, 0), std=(1, 1, 1), seed=0)
    x = torch.rand(32, 3, 8, 8)
    p = batch.draw(32, off)
    out = batch._augment(x, batch.pack(p), 1.0, off)
    assert torch.equal(out[~p["jitter"]], x[~p["jitter"]])
    assert not torch.allclose(out[p["jitter"]], x[p["jitter"]])


# Ops that make the host wait for the device (or whose output size depends on the data).
DATA_DEPENDENT = ("nonzero", "masked_select", "_local_scalar_dense", "item", "index_put", "masked_scatter")


class CountOps(TorchDispatchMode):
    def __init__(self):
        super().__init__()
        self.ops: list[str] = []
        self.bool_indexing = 0

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        name = func.overloadpacket.__name__
        self.ops.append(name)
        if name == "index" and any(t is not None and t.dtype == torch.bool for t in args[1]):
            self.bool_indexing += 1
        return func(*args, **(kwargs or {}))


# aten ops of one MoCo v3 call (two views of one CPU chunk, random draws included) in the sync-free
# code: 945; the limit leaves about 6 % of slack. The boolean-mask code took 994, 40 of them host syncs.
MAX_OPS = 1000


def test_one_call_has_no_data_dependent_ops_and_a_bounded_op_count():
    _, batch = build_views("moco_v3", image_size=16, seed=0)
    views = [torch.randint(0, 256, (batch.cpu_chunk, 3, 16, 16), dtype=torch.uint8) for _ in range(2)]
    with CountOps() as count:
        batch(views)
    bad = [op for op in count.ops if any(op.startswith(d) for d in DATA_DEPENDENT)]
    assert bad == [] and count.bool_indexing == 0
    assert 100 < len(count.ops) <= MAX_OPS
    with CountOps() as ref_count:  # the counter does see the boolean-mask code's host syncs
        reference_augment(views[0], batch.draw(8, MOCO_1), 1 / 255, MOCO_1, batch.mean, batch.std)
    assert ref_count.bool_indexing > 0 and "_local_scalar_dense" in ref_count.ops


def test_parameters_reach_the_kernel_in_one_table():
    batch = BatchAugment([EVERYTHING_HALF], seed=0)
    p = batch.draw(10, EVERYTHING_HALF)
    table = batch.pack(p)
    assert table.shape == (10, BatchAugment._COLUMNS) and table.dtype == torch.float32
    hue_steps = table[:, BatchAugment._HUE_AT : BatchAugment._HUE_AT + 4]
    assert torch.equal(hue_steps.sum(1), p["jitter"].float())  # one hue step per jittered sample


@pytest.mark.slow
def test_compiled_kernel_gives_the_eager_views():
    eager, compiled = BatchAugment([MOCO_2], seed=0), BatchAugment([MOCO_2], seed=0)
    compiled.compile()  # MoCo's second view has every operation: jitter, grayscale, blur, solarize
    x = torch.randint(0, 256, (6, 3, 16, 16), dtype=torch.uint8)
    torch.testing.assert_close(eager(x), compiled(x), atol=1e-5, rtol=1e-5)
