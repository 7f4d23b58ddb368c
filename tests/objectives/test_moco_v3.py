import pytest
import torch
from torch import nn

from r900ssl.errors import DataError
from r900ssl.objectives import build_objective
from r900ssl.objectives.losses import cosine_momentum, infonce_loss
from tests._helpers.objtools import SMALL, images, tiny_encoder


def _moco(encoder="vit_tiny", **kw):
    return build_objective("moco_v3", tiny_encoder(encoder), **{**SMALL["moco_v3"], **kw})


def _views(b=4, seed=0):
    x = images(b, seed=seed)
    return {"views": [x, x.flip(-1) + 0.1 * images(b, seed=seed + 100)]}


def test_family_defaults():
    vit, res = _moco("vit_tiny"), _moco("resnet_tiny")
    assert vit.temperature == 0.2 and res.temperature == 1.0
    linears = lambda m: [x for x in m if isinstance(x, nn.Linear)]
    assert len(linears(vit.projector)) == 3 and len(linears(res.projector)) == 2
    assert isinstance(vit.predictor[-1], nn.BatchNorm1d) and not isinstance(res.predictor[-1], nn.BatchNorm1d)
    assert not vit.projector[-1].affine  # SimCLR-style last BN without gamma/beta
    assert _moco("vit_tiny", temperature=0.5).temperature == 0.5
    assert vit.views == "moco_v3" and vit.export_encoder() is vit.encoder


def test_loss_is_the_symmetric_infonce():
    moco = _moco()
    batch = _views()
    out = moco.training_step(batch, 0)
    x1, x2 = batch["views"]
    expected = infonce_loss(moco.queries(x1), moco.keys(x2), 0.2) + infonce_loss(
        moco.queries(x2), moco.keys(x1), 0.2
    )
    assert out["loss"].item() == pytest.approx(expected.item(), rel=1e-5)


def test_gradients_reach_only_the_online_networks():
    moco = _moco()
    moco.training_step(_views(), 0)["loss"].backward()
    momentum = list(moco.momentum_encoder.parameters()) + list(moco.momentum_projector.parameters())
    assert all(not p.requires_grad and p.grad is None for p in momentum)
    proj = moco.encoder.backbone.patch_embed.proj
    assert not proj.weight.requires_grad and proj.weight.grad is None  # MoCo v3's frozen patch embedding
    assert moco.encoder.backbone.blocks[-1].mlp.fc2.weight.grad.abs().sum() > 0
    assert moco.predictor[0].weight.grad.abs().sum() > 0
    assert not moco.encoder.backbone.pos_embed.requires_grad
    assert _moco(freeze_patch_embed=False).encoder.backbone.patch_embed.proj.weight.requires_grad


@pytest.mark.parametrize("encoder", ["vit_tiny", "resnet_tiny"])
def test_momentum_update_math(encoder):
    moco = _moco(encoder)
    opt = torch.optim.SGD([p for p in moco.parameters() if p.requires_grad], lr=0.5)
    moco.training_step(_views(), 3)["loss"].backward()
    opt.step()
    online = [p.detach().clone() for p in list(moco.encoder.parameters()) + list(moco.projector.parameters())]
    old = [
        p.clone()
        for p in list(moco.momentum_encoder.parameters()) + list(moco.momentum_projector.parameters())
    ]
    assert any(not torch.equal(a, b) for a, b in zip(online, old))
    moco.on_step_end(3, 10)
    m = cosine_momentum(4, 10, 0.99)
    new = list(moco.momentum_encoder.parameters()) + list(moco.momentum_projector.parameters())
    for n, o, s in zip(new, old, online):
        assert torch.allclose(n, m * o + (1 - m) * s, atol=1e-7)
    assert float(moco.momentum) == pytest.approx(m)
    moco.on_step_end(9, 10)  # the schedule ends at 1: the key encoder stops moving
    frozen = [p.clone() for p in new]
    moco.on_step_end(9, 10)
    assert all(torch.equal(a, b) for a, b in zip(frozen, new))


@pytest.mark.parametrize("encoder", ["vit_tiny", "resnet_tiny"])
def test_loss_decreases_on_fixed_views(encoder):
    torch.manual_seed(0)
    moco = _moco(encoder)
    batch = _views(8)
    opt = torch.optim.SGD([p for p in moco.parameters() if p.requires_grad], lr=0.05, momentum=0.9)
    losses = []
    for step in range(8):
        opt.zero_grad()
        loss = moco.training_step(batch, step)["loss"]
        loss.backward()
        opt.step()
        moco.on_step_end(step, 8)
        losses.append(loss.item())
    assert sum(losses[-3:]) / 3 < 0.9 * sum(losses[:3]) / 3


def test_wrong_number_of_views():
    with pytest.raises(
        DataError, match=r"objective 'moco_v3' expects 2 view\(s\) \(views='moco_v3'\), got 1"
    ):
        _moco().training_step({"views": [images()]}, 0)
    with pytest.raises(DataError, match=r"view 1 must be a float \(B, 3, H, W\) tensor, got \(4, 32, 32\)"):
        _moco().training_step({"views": [images(), images()[:, 0]]}, 0)


def test_param_groups_follow_moco_v3_optimisers():
    vit, res = _moco("vit_tiny"), _moco("resnet_tiny")
    trainable = lambda m: {id(p) for p in m.parameters() if p.requires_grad}
    (group,) = vit.param_groups(0.1)  # AdamW on all parameters, biases and norms included
    assert group["weight_decay"] == 0.1 and {id(p) for p in group["params"]} == trainable(vit)
    decay, no_decay = res.param_groups(1e-6)  # LARS: 1-D parameters excluded
    assert all(p.ndim > 1 for p in decay["params"]) and all(p.ndim == 1 for p in no_decay["params"])
    assert no_decay["weight_decay"] == 0.0
    momentum = {id(p) for p in res.momentum_encoder.parameters()}
    assert not momentum & {id(p) for g in (decay, no_decay) for p in g["params"]}


def test_keep_weights_freezes_loaded_embeddings_without_redrawing_them():
    encoder = tiny_encoder("vit_tiny")
    loaded = encoder.backbone.patch_embed.proj.weight.clone(), encoder.backbone.pos_embed.clone()
    moco = build_objective("moco_v3", encoder, keep_weights=True, **SMALL["moco_v3"])
    bb = moco.encoder.backbone
    assert torch.equal(bb.patch_embed.proj.weight, loaded[0]) and torch.equal(bb.pos_embed, loaded[1])
    assert not bb.patch_embed.proj.weight.requires_grad and not bb.pos_embed.requires_grad
    redrawn = _moco().encoder.backbone  # same seed, default: MoCo v3's own init
    assert not torch.equal(redrawn.patch_embed.proj.weight, loaded[0])


def test_vit_views_must_have_the_encoder_size():
    with pytest.raises(
        DataError, match=r"views of size \(16, 16\) and \(16, 16\) do not match the ViT input size \(32, 32\)"
    ):
        _moco().training_step({"views": [images(size=16), images(size=16)]}, 0)
