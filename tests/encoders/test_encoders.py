import argparse
import copy
import json

import pytest
import timm
import torch
from torch import nn

from r900ssl.encoders import (
    ENCODERS,
    build_encoder,
    load_encoder,
    read_metadata,
    save_encoder,
)
from r900ssl.errors import ConfigError, DataError


def _perturbed(encoder, seed):
    """The encoder's state dict with every float tensor replaced by seeded noise (distinct weights)."""
    g = torch.Generator().manual_seed(seed)
    state = {
        k: torch.randn(v.shape, generator=g) if v.is_floating_point() else v.clone()
        for k, v in encoder.backbone.state_dict().items()
    }
    return {k: v.abs() + 0.5 if k.endswith("running_var") else v for k, v in state.items()}


def _images(n=2, size=64, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.randint(0, 256, (n, size, size, 3), generator=g, dtype=torch.uint8)


def _features(encoder, images):
    encoder.eval()
    with torch.no_grad():
        return encoder(encoder.preprocess(images))


def test_registry_lists_the_contract_names_and_rejects_unknown_ones():
    # the contract's names; an encoder added to the registry joins them without editing this test
    assert set(ENCODERS.names()) >= {"vit_small", "vit_base", "resnet50", "resnet18", "vit_tiny", "resnet_tiny"}
    with pytest.raises(ConfigError, match=r"unknown encoder 'vit_smal'; choices: resnet18, .*vit_small"):
        build_encoder("vit_smal")


def test_bad_keyword_names_the_encoder():
    with pytest.raises(ConfigError, match="resnet_tiny"):
        build_encoder("resnet_tiny", num_heads=6)
    with pytest.raises(ConfigError, match="unknown norm 'layer'"):
        build_encoder("resnet_tiny", norm="layer")


@pytest.mark.parametrize("name,dim", [("vit_tiny", 192), ("resnet_tiny", 128)])
def test_tiny_encoders_shapes(name, dim):
    enc = build_encoder(name)
    assert enc.image_size == 64 and enc.feature_dim == dim
    feats = _features(enc, _images(3))
    assert feats.shape == (3, dim)
    if enc.is_vit:
        tokens = enc.forward_tokens(enc.preprocess(_images(3)))
        assert tokens.shape == (3, 1 + enc.num_tokens, dim)
        # forward() is the class token of forward_tokens() (timm global_pool="token").
        enc.eval()
        with torch.no_grad():
            assert torch.allclose(enc.forward_tokens(enc.preprocess(_images(3)))[:, 0], feats, atol=1e-6)
    else:
        with pytest.raises(Exception, match="has no tokens"):
            enc.forward_tokens(enc.preprocess(_images(1)))


def test_vit_small_defaults_to_moco_v3_twelve_heads_and_accepts_timm_six():
    assert build_encoder("vit_small").backbone.blocks[0].attn.num_heads == 12
    six = build_encoder("vit_small", num_heads=6)
    assert six.backbone.blocks[0].attn.num_heads == 6 and six.feature_dim == 384
    assert build_encoder("vit_base").backbone.blocks[0].attn.num_heads == 12


def test_preprocess_accepts_channel_last_and_first_and_normalises():
    enc = build_encoder("resnet_tiny")
    hwc = _images(2, size=64)
    a = enc.preprocess(hwc)
    b = enc.preprocess(hwc.permute(0, 3, 1, 2))
    assert a.shape == (2, 3, 64, 64) and torch.equal(a, b)
    expected = (
        hwc.permute(0, 3, 1, 2).float() / 255 - torch.tensor(enc.mean).view(1, 3, 1, 1)
    ) / torch.tensor(enc.std).view(1, 3, 1, 1)
    assert torch.allclose(a, expected, atol=1e-6)
    assert enc.preprocess(_images(1, size=96)).shape == (1, 3, 64, 64)  # resized to image_size
    with pytest.raises(DataError, match="uint8"):
        enc.preprocess(torch.zeros(1, 64, 64, 3))


def test_freeze_means_no_grad_and_eval_even_after_train():
    enc = build_encoder("resnet_tiny").freeze()
    outer = nn.Sequential(enc)
    outer.train()
    assert not enc.training and not enc.backbone.training
    assert all(not p.requires_grad for p in enc.parameters())
    mean_before = enc.backbone.bn1.running_mean.clone()
    enc(enc.preprocess(_images(4)))
    assert torch.equal(enc.backbone.bn1.running_mean, mean_before)


def test_group_norm_resnet_has_no_batch_norm():
    enc = build_encoder("resnet_tiny", norm="group")
    assert not any(isinstance(m, nn.BatchNorm2d) for m in enc.modules())
    assert any(isinstance(m, nn.GroupNorm) for m in enc.modules())


@pytest.mark.parametrize("name", ["vit_tiny", "resnet_tiny"])
def test_save_load_round_trip_and_plain_timm_load(tmp_path, name):
    enc = build_encoder(name)
    enc.backbone.load_state_dict(_perturbed(enc, 1))
    path = save_encoder(tmp_path / "enc.pt", enc, {"objective": "moco_v3", "steps": 7, "config_hash": "abc"})
    record = read_metadata(path)
    assert record["encoder"] == name and record["meta"]["steps"] == 7 and record["meta"]["data"] is None
    assert json.loads((tmp_path / "enc.pt.json").read_text())["feature_dim"] == enc.feature_dim
    again = load_encoder(path)
    assert again.meta["objective"] == "moco_v3"
    imgs = _images(2)
    assert torch.allclose(_features(enc, imgs), _features(again, imgs))
    # The export is a plain timm state_dict: timm alone rebuilds the backbone from the JSON.
    plain = timm.create_model(record["timm_model"], pretrained=False, num_classes=0, **record["timm_kwargs"])
    plain.load_state_dict(torch.load(path, weights_only=True), strict=True)
    assert not list(tmp_path.glob("*.tmp-*"))


def _vit_formats(state):
    """Fake release checkpoints of a ViT in the layouts of timm, MAE, MoCo v3 and DINO."""
    decoy = {k: torch.zeros_like(v) if v.is_floating_point() else v for k, v in state.items()}
    return {
        "timm": dict(state, **{"head.weight": torch.zeros(10, 192), "head.bias": torch.zeros(10)}),
        "mae": {
            "model": dict(
                state,
                mask_token=torch.zeros(1, 1, 128),
                **{
                    "decoder_embed.weight": torch.zeros(128, 192),
                    "decoder_blocks.0.norm1.weight": torch.zeros(128),
                },
            ),
            "args": argparse.Namespace(mask_ratio=0.75, model="mae_vit_tiny"),
            "epoch": 799,
        },
        "moco_v3": {
            "epoch": 300,
            "arch": "vit_small",
            "state_dict": {
                **{f"module.base_encoder.{k}": v for k, v in state.items()},
                "module.base_encoder.head.0.weight": torch.zeros(4096, 192),
                **{f"module.momentum_encoder.{k}": v for k, v in decoy.items()},
                "module.predictor.0.weight": torch.zeros(4096, 256),
            },
        },
        "dino_full": {
            "student": {
                **{f"module.backbone.{k}": v for k, v in decoy.items()},
                "module.head.last_layer.weight_g": torch.zeros(65536, 1),
            },
            "teacher": {
                **{f"backbone.{k}": v for k, v in state.items()},
                "head.mlp.0.weight": torch.zeros(2048, 192),
            },
            "args": argparse.Namespace(arch="vit_small"),
        },
        "dino_backbone": dict(state),
        "r900ssl_run": {
            "module": {
                **{f"encoder.backbone.{k}": v for k, v in state.items()},
                **{f"momentum_encoder.backbone.{k}": v for k, v in decoy.items()},
            },
            "step": 10,
        },
    }


@pytest.mark.parametrize("fmt", ["timm", "mae", "moco_v3", "dino_full", "dino_backbone", "r900ssl_run"])
def test_foreign_vit_checkpoints_load_the_right_backbone(tmp_path, fmt):
    ref = build_encoder("vit_tiny")
    state = _perturbed(ref, 2)
    ref.backbone.load_state_dict(state)
    path = tmp_path / f"{fmt}.pth"
    torch.save(_vit_formats(state)[fmt], path)
    enc = load_encoder(path, "vit_tiny")
    for k, v in enc.backbone.state_dict().items():
        assert torch.equal(v, state[k]), (fmt, k)


def test_moco_v3_resnet_checkpoint_drops_projector(tmp_path):
    ref = build_encoder("resnet_tiny")
    state = _perturbed(ref, 3)
    ckpt = {
        "state_dict": {
            **{f"module.base_encoder.{k}": v for k, v in state.items()},
            "module.base_encoder.fc.0.weight": torch.zeros(4096, 128),
        }
    }
    torch.save(ckpt, tmp_path / "r.pth")
    enc = build_encoder("resnet_tiny", pretrained=str(tmp_path / "r.pth"))
    assert torch.equal(enc.backbone.conv1.weight, state["conv1.weight"])


def test_mismatching_checkpoint_names_missing_and_unexpected_keys(tmp_path):
    ref = build_encoder("vit_tiny")
    state = ref.backbone.state_dict()
    del state["blocks.3.mlp.fc2.weight"]
    state["blocks.4.mlp.fc2.weight"] = torch.zeros(192, 768)
    torch.save(state, tmp_path / "bad.pth")
    with pytest.raises(DataError) as info:
        load_encoder(tmp_path / "bad.pth", "vit_tiny")
    msg = str(info.value)
    assert "\n" not in msg and "1 missing keys: blocks.3.mlp.fc2.weight" in msg
    assert "1 unexpected keys: blocks.4.mlp.fc2.weight" in msg
    torch.save(build_encoder("resnet_tiny").backbone.state_dict(), tmp_path / "resnet.pth")
    with pytest.raises(DataError, match=r"does not fit encoder 'vit_tiny'.*missing keys: blocks"):
        load_encoder(tmp_path / "resnet.pth", "vit_tiny")


def test_shape_mismatch_is_one_line(tmp_path):
    state = build_encoder("vit_tiny").backbone.state_dict()
    state["cls_token"] = torch.zeros(1, 1, 100)
    torch.save(state, tmp_path / "v.pth")
    with pytest.raises(DataError, match=r"cls_token has shape \(1, 1, 100\), expected \(1, 1, 192\)$"):
        load_encoder(tmp_path / "v.pth", "vit_tiny")


def test_position_embedding_is_resampled_for_another_image_size(tmp_path):
    enc = build_encoder("vit_tiny")
    save_encoder(tmp_path / "e.pt", enc, {})
    small = load_encoder(tmp_path / "e.pt", image_size=32)
    assert small.image_size == 32 and small.backbone.pos_embed.shape == (1, 1 + 16, 192)
    assert _features(small, _images(1, size=32)).shape == (1, 192)


class _Evil:
    def __reduce__(self):
        return (print, ("this must never run",))


def test_loads_are_weights_only(tmp_path):
    torch.save({"model": {"x": torch.zeros(1)}, "evil": _Evil()}, tmp_path / "evil.pth")
    with pytest.raises(DataError, match="weights_only=True"):
        load_encoder(tmp_path / "evil.pth", "vit_tiny")


def test_missing_files_and_metadata_are_explained(tmp_path):
    with pytest.raises(DataError, match="does not exist"):
        load_encoder(tmp_path / "nope.pt", "vit_tiny")
    torch.save(build_encoder("vit_tiny").backbone.state_dict(), tmp_path / "x.pt")
    with pytest.raises(DataError, match="pass the encoder name"):
        load_encoder(tmp_path / "x.pt")


def test_export_records_the_head_count_that_build_encoder_restores(tmp_path):
    # 12-head and 3-head ViT weights have the same shapes: without the export's record the load "works".
    from r900ssl.encoders import build_encoder, save_encoder
    from r900ssl.errors import ConfigError

    encoder = build_encoder("vit_tiny", num_heads=12)
    path = tmp_path / "encoder.pt"
    save_encoder(path, encoder, {"objective": "moco_v3"})

    rebuilt = build_encoder("vit_tiny", pretrained=str(path))
    assert rebuilt.backbone.blocks[0].attn.num_heads == 12
    with pytest.raises(ConfigError, match="exported with num_heads=12, but num_heads=3 was asked for"):
        build_encoder("vit_tiny", pretrained=str(path), num_heads=3)
    with pytest.raises(ConfigError, match="holds encoder 'vit_tiny', not 'resnet_tiny'"):
        build_encoder("resnet_tiny", pretrained=str(path))


@pytest.mark.parametrize("norm", ["batch", "group"])
def test_a_channels_last_resnet_gives_the_features_of_the_plain_layout(norm):
    torch.manual_seed(0)
    enc = build_encoder("resnet_tiny", norm=norm)
    enc.backbone.load_state_dict(_perturbed(enc, 3))
    plain = copy.deepcopy(enc.backbone)
    assert not enc.channels_last
    enc.to(memory_format=torch.channels_last)  # what the trainer does on CUDA
    assert enc.channels_last and enc.backbone.conv1.weight.is_contiguous(memory_format=torch.channels_last)
    seen = []
    enc.backbone.conv1.register_forward_pre_hook(
        lambda m, args: seen.append(args[0].is_contiguous(memory_format=torch.channels_last))
    )
    x = enc.preprocess(_images(3)).contiguous()
    for mode in (False, True):  # eval (running statistics) and train (batch statistics)
        enc.train(mode)
        plain.train(mode)
        with torch.no_grad():
            torch.testing.assert_close(enc(x), plain(x), atol=1e-5, rtol=1e-3)  # features ~1e6
    assert seen == [True, True]  # the images were converted to the weights' layout
    vit = build_encoder("vit_tiny").to(memory_format=torch.channels_last)
    assert not vit.channels_last  # ViTs take their images as they come
