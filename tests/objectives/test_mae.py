import pytest
import torch

from r900ssl.encoders.posembed import sincos_pos_embed_2d
from r900ssl.errors import ConfigError, DataError
from r900ssl.objectives import build_objective
from r900ssl.objectives.losses import mae_loss, patchify
from tests._helpers.objtools import SMALL, images, tiny_encoder


def _mae(**kw):
    return build_objective("mae", tiny_encoder("vit_tiny"), **{**SMALL["mae"], **kw})


def test_shapes_and_masking():
    mae = _mae()
    x = images(3)
    tokens, mask, _ = mae.encode_visible(x, torch.Generator().manual_seed(0))
    assert tokens.shape == (3, 1 + 4, 192)  # class token + 25 % of 16 patches
    assert mask.shape == (3, 16) and mask.sum(1).tolist() == [12.0] * 3
    pred, mask = mae.reconstruct(x)
    assert pred.shape == (3, 16, 8 * 8 * 3)
    out = mae.training_step({"views": [x]}, step=0)
    assert out["loss"].ndim == 0 and torch.isfinite(out["loss"])
    assert float(out["mask_ratio"]) == pytest.approx(0.75)
    assert mae.views == "mae" and mae.export_encoder() is mae.encoder


def test_visible_patches_see_only_visible_pixels():
    # Changing the pixels of a masked patch must not change the encoder output of the visible tokens.
    mae = _mae().eval()
    x = images(1)
    _, mask, _ = mae.encode_visible(x, torch.Generator().manual_seed(1))
    masked = int(torch.nonzero(mask[0])[0])
    r, c = divmod(masked, 4)
    y = x.clone()
    y[:, :, r * 8 : (r + 1) * 8, c * 8 : (c + 1) * 8] += 5.0
    a, _, _ = mae.encode_visible(x, torch.Generator().manual_seed(1))
    b, _, _ = mae.encode_visible(y, torch.Generator().manual_seed(1))
    assert torch.allclose(a, b)


def test_fixed_sincos_position_embedding_and_gradients():
    mae = _mae()
    pos = mae.encoder.backbone.pos_embed
    assert not pos.requires_grad
    assert torch.allclose(pos, sincos_pos_embed_2d(192, (4, 4), num_prefix=1))
    mae.training_step({"views": [images()]}, 0)["loss"].backward()
    assert pos.grad is None
    assert mae.encoder.backbone.blocks[0].attn.qkv.weight.grad.abs().sum() > 0
    assert mae.decoder.mask_token.grad.abs().sum() > 0


def test_loss_decreases_on_fixed_images():
    torch.manual_seed(0)
    mae = _mae()
    x, gen = images(8, seed=3), 123

    def held_out_loss():
        with torch.no_grad():
            pred, mask = mae.reconstruct(x, torch.Generator().manual_seed(gen))
            return float(mae_loss(pred, patchify(x, 8), mask))

    before = held_out_loss()
    opt = torch.optim.AdamW(mae.parameters(), lr=2e-3)
    for step in range(25):
        opt.zero_grad()
        mae.training_step({"views": [x]}, step)["loss"].backward()
        opt.step()
    assert held_out_loss() < 0.8 * before


def test_bad_inputs():
    with pytest.raises(ConfigError, match="objective 'mae' needs a ViT encoder, got 'resnet_tiny'"):
        build_objective("mae", tiny_encoder("resnet_tiny"))
    with pytest.raises(ConfigError, match="mask_ratio must be in"):
        _mae(mask_ratio=1.5)
    mae = _mae()
    with pytest.raises(DataError, match=r"expects 1 view\(s\) \(views='mae'\), got 2"):
        mae.training_step({"views": [images(), images()]}, 0)
    with pytest.raises(DataError, match=r"MAE view has size \(16, 16\), the ViT expects \(32, 32\)"):
        mae.training_step({"views": [images(size=16)]}, 0)
    with pytest.raises(DataError, match="expects batch="):
        mae.training_step({"images": images()}, 0)
