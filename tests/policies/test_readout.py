"""Spatial readouts of a frozen encoder for BC-GMM: keypoints, robomimic's spatial softmax, attention
pooling, caching."""

import pytest
import torch

from r900ssl.errors import ConfigError, DataError
from r900ssl.policies import build_policy
from r900ssl.policies.base import load_policy
from r900ssl.policies.normalize import Normalizer
from r900ssl.policies.readout import AttentionPoolReadout, SpatialSoftmaxReadout, keypoints


def test_keypoints_find_a_peak_on_the_grid():
    grid = torch.zeros(1, 9, 2)
    grid[0, 2, 0] = 50.0  # channel 0 peaks at row 0, column 2 -> (x, y) = (1, -1)
    grid[0, 6, 1] = 50.0  # channel 1 peaks at row 2, column 0 -> (-1, 1)
    kp = keypoints(grid)
    assert torch.allclose(kp, torch.tensor([[1.0, -1.0, -1.0, 1.0]]), atol=1e-4)


def test_spatial_softmax_reads_flat_or_grid_and_trains_its_temperature():
    ro = SpatialSoftmaxReadout(channels=8, num_kp=4)
    grid = torch.randn(3, 16, 8)
    assert torch.allclose(ro(grid), ro(grid.flatten(1)))
    ro(grid).sum().backward()
    assert ro.temperature.grad is not None and ro.proj.weight.grad is not None


def test_attention_pooling_reads_flat_or_grid_and_ignores_where_tokens_sit():
    """One query over the positions: the output does not change when the tokens are shuffled (it knows a
    token's place only from what the token holds), while a spatial softmax's keypoints move."""
    torch.manual_seed(0)
    ro, ss = AttentionPoolReadout(channels=8, dim=12, heads=3), SpatialSoftmaxReadout(channels=8, num_kp=4)
    grid = torch.randn(3, 16, 8)
    out = ro(grid)
    assert out.shape == (3, 12) and ro.out_dim == 12
    assert torch.allclose(out, ro(grid.flatten(1)))
    shuffled = grid[:, torch.randperm(16)]
    assert torch.allclose(ro(shuffled), out, atol=1e-6)
    assert not torch.allclose(ss(shuffled), ss(grid), atol=1e-3)
    out.sum().backward()
    assert ro.query.grad is not None and ro.proj.weight.grad is not None
    with pytest.raises(DataError, match="a grid of 20 numbers is not a multiple of 8 channels"):
        ro(torch.randn(2, 20))
    with pytest.raises(ConfigError, match="attn_dim=10 must be a positive multiple of attn_heads=4"):
        AttentionPoolReadout(channels=8, dim=10, heads=4)


@pytest.mark.parametrize(
    "readout,dim", [("pooled", 192), ("keypoints", 384), ("spatial_softmax", 64 * 192), ("attention", 64 * 192)]
)
def test_cached_features_give_the_same_mixture_as_frames(readout, dim, tmp_path):
    torch.manual_seed(0)
    policy = build_policy("bc_gmm", encoder={"name": "vit_tiny", "checkpoint": None, "freeze": True},
                          hidden_dims=[16], readout=readout, num_kp=8)
    assert policy.feature_dim == dim
    policy.set_normalizer(Normalizer.fit({"action": torch.rand(9, 5), "proprio": torch.rand(9, 5)}))
    frames = torch.randint(0, 255, (2, 1, 64, 64, 3), dtype=torch.uint8)
    prop = torch.rand(2, 1, 5)
    feat = policy.encoder.encode_uint8(frames[:, 0])
    assert feat.shape == (2, dim)
    m1, _, _ = policy.mixture({"top_rgb": frames, "proprio": prop})
    m2, _, _ = policy.mixture({"feature": feat[:, None], "proprio": prop})
    assert torch.allclose(m1, m2, atol=1e-5)
    loaded = load_policy(policy.save(tmp_path / "p.pt"))
    m3, _, _ = loaded.mixture({"top_rgb": frames, "proprio": prop})
    assert torch.allclose(m1, m3, atol=1e-5)


def test_readouts_have_distinct_cache_keys_and_encoder_stays_frozen():
    enc = {"name": "vit_tiny", "checkpoint": None, "freeze": True}
    torch.manual_seed(0)
    a = build_policy("bc_gmm", encoder=enc, hidden_dims=[8], readout="pooled")
    torch.manual_seed(0)
    b = build_policy("bc_gmm", encoder=enc, hidden_dims=[8], readout="keypoints")
    assert a.encoder.fingerprint() != b.encoder.fingerprint()
    for readout in ("spatial_softmax", "attention"):
        c = build_policy("bc_gmm", encoder=enc, hidden_dims=[8], readout=readout)
        assert not any(p.requires_grad for p in c.encoder.parameters())
        assert all(p.requires_grad for p in c.readout.parameters())


def test_unknown_readout_is_one_line():
    with pytest.raises(ConfigError, match="unknown readout 'sum'; choices: pooled, keypoints, spatial_softmax, attention"):
        build_policy("bc_gmm", encoder={"name": "resnet_tiny"}, readout="sum")


@pytest.mark.parametrize("readout", ["spatial_softmax", "attention"])
def test_feature_norm_standardises_each_token_channel_before_the_trained_readout(tmp_path, readout):
    """With ``feature_norm`` the grid is standardised per channel over frames and positions (the
    statistics derived from the dataset's per-dimension ones), and a saved policy keeps them."""
    from r900ssl.policies.normalize import FieldNormalizer

    torch.manual_seed(0)
    policy = build_policy("bc_gmm", encoder={"name": "vit_tiny", "checkpoint": None, "freeze": True},
                          hidden_dims=[16], readout=readout, num_kp=8, feature_norm=True)
    n, c = 64, policy.encoder.channels
    grid = torch.randn(40, n, c) * torch.rand(c) * 3 + torch.randn(c) * 5 + torch.randn(n, 1)
    norm = Normalizer.fit({"action": torch.rand(9, 5), "proprio": torch.rand(9, 5)})
    norm.fields["feature"] = FieldNormalizer.fit(grid.flatten(1), mode="gaussian")
    policy.set_normalizer(norm)
    token = policy.normalizer["token"]
    flat = grid.reshape(-1, c)
    assert torch.allclose(token.offset, flat.mean(0), atol=1e-4)
    assert torch.allclose(1 / token.scale, flat.std(0, unbiased=False), rtol=1e-4)
    # the readout sees the standardised grid: the mixture equals one computed from it by hand
    prop = torch.rand(2, 1, 5)
    expected_in = policy.readout((grid[:2] - flat.mean(0)) / flat.std(0, unbiased=False))
    x = torch.cat([expected_in, policy.normalizer["proprio"].normalize(prop[:, -1])], dim=-1)
    means, _, _ = policy.head(x)
    m, _, _ = policy.mixture({"feature": grid[:2].flatten(1)[:, None], "proprio": prop})
    assert torch.allclose(m, torch.tanh(means), atol=1e-4)  # robomimic tanh means (the default)
    loaded = load_policy(policy.save(tmp_path / "p.pt"))
    assert torch.allclose(loaded.mixture({"feature": grid[:2].flatten(1)[:, None], "proprio": prop})[0], m, atol=1e-5)


def test_a_spatial_softmax_checkpoint_without_token_statistics_loads_as_trained(tmp_path):
    """Saved before the per-channel statistics existed: trained on the raw grid, loaded with identity ones."""
    torch.manual_seed(0)
    policy = build_policy("bc_gmm", encoder={"name": "vit_tiny", "checkpoint": None, "freeze": True},
                          hidden_dims=[16], readout="spatial_softmax", num_kp=8, feature_norm=True)
    policy.set_normalizer(Normalizer.fit({"action": torch.rand(9, 5), "proprio": torch.rand(9, 5)}))
    ckpt = policy.checkpoint()
    ckpt["state_dict"] = {k: v for k, v in ckpt["state_dict"].items() if ".token." not in k}
    torch.save(ckpt, tmp_path / "old.pt")
    loaded = load_policy(tmp_path / "old.pt")
    grid = torch.randn(2, 1, 64 * 192)
    prop = torch.rand(2, 1, 5)
    assert torch.allclose(loaded.mixture({"feature": grid, "proprio": prop})[0],
                          policy.mixture({"feature": grid, "proprio": prop})[0], atol=1e-6)
