import math

import pytest
import torch

from r900ssl.encoders import build_encoder
from r900ssl.errors import DataError
from r900ssl.objectives import build_objective
from r900ssl.objectives.dino import multicrop_forward
from r900ssl.objectives.losses import cosine_momentum, dino_loss, update_center
from tests._helpers.objtools import SMALL, images, tiny_encoder


def _dino(encoder="vit_tiny", **kw):
    return build_objective("dino", tiny_encoder(encoder), **{**SMALL["dino"], **kw})


def _crops(b=4, n_local=2, seed=0):
    g = images(b, seed=seed)
    return {"views": [g, g.flip(-1)] + [images(b, size=16, seed=seed + 1 + i) for i in range(n_local)]}


def _params(*modules):
    return [p for m in modules for p in m.parameters()]


@pytest.mark.parametrize("encoder", ["vit_tiny", "resnet_tiny"])
def test_multicrop_shapes_and_loss_wiring(encoder):
    dino = _dino(encoder)
    batch = _crops()
    with torch.no_grad():
        student = multicrop_forward(dino.encoder, dino.head, batch["views"])
        teacher = multicrop_forward(dino.teacher_encoder, dino.teacher_head, batch["views"][:2])
    assert student.shape == (4, 4, 64) and teacher.shape == (2, 4, 64)
    center = dino.center.clone()
    out = dino.training_step(batch, 0)
    assert float(out["loss"].detach()) == pytest.approx(
        float(dino_loss(student, teacher, center, 0.1, 0.04)), rel=1e-5
    )
    # the centre moved by one EMA step towards the teacher's batch mean, after the loss used the old one
    assert torch.allclose(dino.center, update_center(center, teacher, 0.9))
    assert 0 < float(out["teacher_entropy"]) <= torch.log(torch.tensor(64.0)) + 1e-4
    assert dino.export_encoder() is dino.teacher_encoder


def test_teacher_gets_no_gradient_and_last_layer_is_frozen_at_first():
    dino = _dino(freeze_last_layer_steps=2)
    last = list(dino.head.last_layer.parameters())
    magnitude = dino.head.last_layer.parametrizations.weight.original0
    assert not magnitude.requires_grad  # norm_last_layer: |w| fixed at 1
    for step, frozen in ((0, True), (1, True), (2, False)):
        dino.zero_grad(set_to_none=True)
        dino.training_step(_crops(), step)["loss"].backward()
        dino.on_after_backward(step)
        assert all(p.grad is None for p in _params(dino.teacher_encoder, dino.teacher_head))
        assert all((p.grad is None) == frozen for p in last if p.requires_grad)
        assert dino.encoder.backbone.blocks[0].attn.qkv.weight.grad.abs().sum() > 0


def test_teacher_ema_math():
    dino = _dino()
    opt = torch.optim.SGD([p for p in dino.parameters() if p.requires_grad], lr=1.0)
    dino.training_step(_crops(), 0)["loss"].backward()
    opt.step()
    student = [p.detach().clone() for p in _params(dino.encoder, dino.head)]
    old = [p.clone() for p in _params(dino.teacher_encoder, dino.teacher_head)]
    dino.on_step_end(5, 20)
    m = cosine_momentum(5, 20, 0.996)
    for n, o, s in zip(_params(dino.teacher_encoder, dino.teacher_head), old, student):
        assert torch.allclose(n, m * o + (1 - m) * s, atol=1e-7)
    assert float(dino.momentum_teacher) == pytest.approx(m)


def test_teacher_temperature_warmup_is_used():
    dino = _dino(warmup_teacher_temp=0.04, teacher_temp=0.07, warmup_teacher_temp_steps=11)
    assert float(dino.training_step(_crops(), 0)["teacher_temp"]) == pytest.approx(0.04)
    assert float(dino.training_step(_crops(), 5)["teacher_temp"]) == pytest.approx(0.055)
    assert float(dino.training_step(_crops(), 10)["teacher_temp"]) == pytest.approx(0.07)
    assert float(dino.training_step(_crops(), 50)["teacher_temp"]) == pytest.approx(0.07)


def test_loss_decreases_on_fixed_crops():
    # With the teacher and centre held fixed (momentum 1) DINO is plain distillation: the student's
    # cross-entropy to the fixed targets must go down. (With a moving teacher the loss is not monotone.)
    torch.manual_seed(0)
    dino = _dino("vit_tiny", momentum_teacher=1.0, center_momentum=1.0)
    batch = _crops(4)
    opt = torch.optim.AdamW([p for p in dino.parameters() if p.requires_grad], lr=1e-3)
    losses = []
    for step in range(8):
        opt.zero_grad()
        loss = dino.training_step(batch, step)["loss"]
        loss.backward()
        dino.on_after_backward(step)
        opt.step()
        dino.on_step_end(step, 8)
        losses.append(loss.item())
    assert sum(losses[-3:]) / 3 < 0.9 * sum(losses[:3]) / 3


def test_bad_views():
    dino = _dino()
    with pytest.raises(DataError, match="expects >= 2 views, got 1"):
        dino.training_step({"views": [images()]}, 0)
    with pytest.raises(DataError, match="first 2 views are the global crops and must have the same shape"):
        dino.training_step({"views": [images(), images(size=16)]}, 0)
    with pytest.raises(
        DataError, match=r"sizes \[\(12, 12\), \(32, 32\)\] must be multiples of the ViT patch size 8"
    ):
        dino.training_step({"views": [images(), images(), images(size=12)]}, 0)
    with pytest.raises(DataError, match=r"same batch size, got \[4, 4, 2\]"):
        dino.training_step({"views": [images(), images(), images(2, size=16)]}, 0)


def test_teacher_has_no_stochastic_depth():
    from timm.layers import DropPath

    torch.manual_seed(0)
    encoder = build_encoder("vit_tiny", image_size=32, drop_path_rate=0.1)
    dino = build_objective("dino", encoder, **SMALL["dino"])
    rates = lambda m: [x.drop_prob for x in m.modules() if isinstance(x, DropPath)]
    assert max(rates(dino.encoder)) > 0 and set(rates(dino.teacher_encoder)) == {0.0}


def test_uniform_collapse_is_read_from_the_teacher_entropy():
    from r900ssl.objectives.dino import uniform_collapse

    log64 = math.log(64)
    assert uniform_collapse(log64, 64) == (
        "DINO collapsed to the uniform output: teacher entropy 4.159 of log 64 = 4.159 at the end of training"
    )
    assert uniform_collapse(0.98 * log64, 64) is not None
    assert uniform_collapse(0.9 * log64, 64) is None and uniform_collapse(0.0, 64) is None
    dino = _dino()
    assert dino.collapse({"loss": 4.16}) is None  # no teacher entropy logged: nothing to judge
    assert "uniform" in dino.collapse({"teacher_entropy": log64})
    moco = build_objective("moco_v3", tiny_encoder("vit_tiny"), **SMALL["moco_v3"])
    assert moco.collapse({"loss": 0.0}) is None
