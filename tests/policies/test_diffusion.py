"""Diffusion Policy: UNet/FiLM, GroupNorm encoder, DDPM loss, DDPM/DDIM sampling, EMA, action chunks."""

import numpy as np
import pytest
import torch
from torch import nn

from r900ssl.engine.ema import ema_update_module
from r900ssl.errors import ConfigError
from r900ssl.policies import build_policy
from r900ssl.policies.diffusion import ema_decay
from r900ssl.policies.obs_encoder import SpatialSoftmax, replace_batchnorm_with_groupnorm
from r900ssl.policies.unet1d import ConditionalUnet1D

TINY = {
    "encoder": {"name": "resnet_tiny"},
    "image_size": 64,
    "down_dims": [16, 32],
    "step_embed_dim": 16,
    "n_groups": 4,
    "num_kp": 8,
    "feature_dim": 16,
}


def tiny_policy(**kw):
    torch.manual_seed(0)
    return build_policy("diffusion", **{**TINY, **kw})


def fixed_batch(n=8, seed=0):
    g = torch.Generator().manual_seed(seed)
    t = torch.linspace(0, 1, 16)
    # Smooth action sequences that depend on the proprio, so the condition carries information.
    proprio = torch.rand(n, 2, 5, generator=g)
    action = proprio[:, -1:, :] + 0.3 * torch.sin(6 * t)[None, :, None] * torch.ones(n, 1, 5)
    images = torch.randint(0, 256, (n, 2, 64, 64, 3), dtype=torch.uint8, generator=g)
    return {"obs": {"top_rgb": images, "proprio": proprio}, "action": action}


def test_unet_shapes_and_film_conditioning():
    torch.manual_seed(0)
    net = ConditionalUnet1D(
        action_dim=5, global_cond_dim=12, step_embed_dim=16, down_dims=(16, 32, 64), n_groups=4
    )
    x = torch.randn(3, 16, 5)
    cond = torch.randn(3, 12)
    out = net(x, torch.tensor([0, 10, 99]), cond)
    assert out.shape == (3, 16, 5)
    assert net(torch.randn(2, 8, 5), 5, cond[:2]).shape == (2, 8, 5)
    # FiLM: another condition (or diffusion step) changes the prediction.
    assert (net(x, 10, cond) - net(x, 10, cond + 1.0)).abs().max() > 1e-3
    assert (net(x, 10, cond) - net(x, 60, cond)).abs().max() > 1e-3
    with pytest.raises(ConfigError, match="horizon 10 is not a multiple of 4"):
        net(torch.randn(1, 10, 5), 0, cond[:1])


def test_group_norm_replaces_every_batch_norm():
    policy = tiny_policy()
    assert not any(isinstance(m, nn.modules.batchnorm._BatchNorm) for m in policy.modules())
    norms = [m for m in policy.obs_encoder.backbone.modules() if isinstance(m, nn.GroupNorm)]
    assert norms and all(m.num_groups == max(1, m.num_channels // 16) for m in norms)
    # The encoder pools with a spatial softmax (the hybrid's robomimic VisualCore).
    assert isinstance(policy.obs_encoder.pool[0], SpatialSoftmax)


def test_replace_batchnorm_counts_groups_like_diffusion_policy():
    model = nn.Sequential(nn.Conv2d(3, 64, 3), nn.BatchNorm2d(64), nn.Sequential(nn.BatchNorm2d(256)))
    replace_batchnorm_with_groupnorm(model)
    assert [(m.num_groups, m.num_channels) for m in model.modules() if isinstance(m, nn.GroupNorm)] == [
        (4, 64),
        (16, 256),
    ]


def test_spatial_softmax_needs_more_than_one_position():
    with pytest.raises(ConfigError, match="the 29px crop gives 1x1; use a larger image_size or pool=avg"):
        tiny_policy(image_size=32)
    assert tiny_policy(image_size=32, pool="avg").obs_encoder.feature_grid == (1, 1)


def test_vit_vision_net_crops_to_whole_patches():
    policy = tiny_policy(encoder={"name": "vit_tiny"}, sampler="ddim", num_inference_steps=2)
    # 64 px * 76/84 = 58 px, rounded down to 7 patches of 8 px; the tokens form a 7 x 7 map.
    assert policy.obs_encoder.crop.crop == 56 and policy.obs_encoder.feature_grid == (7, 7)
    obs = fixed_batch(1)["obs"]
    chunk = policy.eval().predict_action(
        {"top_rgb": obs["top_rgb"][0].numpy(), "proprio": obs["proprio"][0].numpy()}
    )
    assert chunk.shape == (8, 5)


def test_spatial_softmax_finds_the_peak():
    ss = SpatialSoftmax(1, num_kp=1, temperature=0.01)
    ss.keypoints.weight.data.fill_(1.0)
    ss.keypoints.bias.data.zero_()
    fmap = torch.zeros(1, 1, 5, 9)
    fmap[0, 0, 4, 0] = 10.0  # bottom-left corner
    assert torch.allclose(ss(fmap), torch.tensor([[-1.0, 1.0]]), atol=1e-4)


def _eval_loss(policy, batch):
    torch.manual_seed(123)  # same noise and steps before and after training
    with torch.no_grad():
        return float(np.mean([float(policy.training_step(batch, 0)["loss"]) for _ in range(4)]))


@pytest.mark.slow
def test_ddpm_noise_prediction_loss_decreases():
    policy = tiny_policy(use_ema=False)
    batch = fixed_batch(4)
    from r900ssl.policies.normalize import Normalizer

    policy.set_normalizer(Normalizer.fit({"action": batch["action"], "proprio": batch["obs"]["proprio"]}))
    before = _eval_loss(policy, batch)
    opt = torch.optim.AdamW(policy.param_groups(1e-6), lr=3e-3)
    policy.train()
    for step in range(80):
        loss = policy.training_step(batch, step)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    after = _eval_loss(policy, batch)
    assert after < 0.7 * before, (before, after)


@pytest.mark.slow
def test_ddpm_and_ddim_sampling_shapes_and_seed_determinism():
    obs = fixed_batch(2)["obs"]
    for sampler, steps in (("ddpm", 100), ("ddim", 10)):
        policy = tiny_policy(sampler=sampler, num_inference_steps=steps).eval()
        a = policy.sample_actions(obs["top_rgb"], obs["proprio"], torch.Generator().manual_seed(5))
        b = policy.sample_actions(obs["top_rgb"], obs["proprio"], torch.Generator().manual_seed(5))
        c = policy.sample_actions(obs["top_rgb"], obs["proprio"], torch.Generator().manual_seed(6))
        assert a.shape == (2, 16, 5)
        assert len(policy.sample_scheduler.timesteps) == steps
        assert torch.equal(a, b)
        assert not torch.allclose(a, c)
    with pytest.raises(ConfigError, match="use sampler=ddim"):
        tiny_policy(sampler="ddpm", num_inference_steps=10)
    # A DDPM-trained policy switched to DDIM 10 at evaluation time.
    policy = tiny_policy().set_sampler("ddim", 10)
    assert policy.config["sampler"] == "ddim" and policy.predict_action(
        {"top_rgb": obs["top_rgb"][0].numpy(), "proprio": obs["proprio"][0].numpy()}
    ).shape == (8, 5)
    assert len(policy.sample_scheduler.timesteps) == 10


def test_ema_decay_matches_the_power_law():
    assert ema_decay(0) == ema_decay(1) == 0.0  # the first updates copy the weights
    assert ema_decay(2) == pytest.approx(1 - 2**-0.75)
    assert ema_decay(101, inv_gamma=1.0, power=0.75) == pytest.approx(1 - 101**-0.75)
    assert ema_decay(10**9) == 0.9999  # capped at max_value
    assert ema_decay(11, update_after_step=10) == 0.0
    assert ema_decay(12, update_after_step=10) == pytest.approx(1 - 2**-0.75)


def test_ema_update_and_use_at_inference():
    shadow, model = nn.Linear(2, 2), nn.Linear(2, 2)
    model.weight.data.fill_(1.0)
    shadow.weight.data.fill_(3.0)
    ema_update_module(shadow, model, decay=0.25)
    assert torch.allclose(shadow.weight, torch.full((2, 2), 0.25 * 3 + 0.75 * 1))

    policy = tiny_policy(ema_power=0.75)
    with torch.no_grad():
        for p in policy.unet.parameters():
            p.add_(1.0)
    policy.on_step_end(0, 10)  # decay 0 for the first two updates: the EMA copy equals the weights
    policy.on_step_end(1, 10)
    assert all(torch.equal(a, b) for a, b in zip(policy.ema["unet"].parameters(), policy.unet.parameters()))
    with torch.no_grad():
        for p in policy.unet.parameters():
            p.add_(1.0)
    policy.on_step_end(2, 10)  # decay d = 1 - 2**-0.75: w - ema = d * (w_new - w_old) = d
    w_ema, w = next(policy.ema["unet"].parameters()), next(policy.unet.parameters()).detach()
    torch.testing.assert_close(w - w_ema, torch.full_like(w, 1 - 2**-0.75), atol=1e-5, rtol=0)
    assert int(policy.ema_updates) == 3
    assert policy.inference_modules()[1] is policy.ema["unet"]
    assert all(not p.requires_grad for p in policy.ema.parameters())
    assert sum(p.numel() for g in policy.param_groups(0.0) for p in g["params"]) == sum(
        p.numel() for p in policy.trained_modules().parameters()
    )


def test_predict_action_executes_8_of_16_from_the_current_step(tmp_path):
    policy = tiny_policy(sample_seed=3, sampler="ddim", num_inference_steps=5).eval()
    obs = fixed_batch(1)["obs"]
    policy.reset()
    chunk = policy.predict_action(
        {"top_rgb": obs["top_rgb"][0].numpy(), "proprio": obs["proprio"][0].numpy()}
    )
    full = policy.sample_actions(obs["top_rgb"], obs["proprio"], torch.Generator().manual_seed(3))[0]
    assert chunk.shape == (8, 5) and chunk.dtype == np.float32
    np.testing.assert_allclose(chunk, full[1:9].numpy(), atol=1e-6)  # n_obs_steps - 1 = 1 onwards

    # reset(seed) restarts the episode's noise stream; frames of another size are resized first
    # (a 2x nearest-upsampled frame area-resizes back to the original exactly).
    big = {"top_rgb": np.repeat(np.repeat(obs["top_rgb"][0].numpy(), 2, axis=1), 2, axis=2),
           "proprio": obs["proprio"][0].numpy()}  # fmt: skip
    policy.reset(seed=3)
    a, b = policy.predict_action(big), policy.predict_action(big)
    np.testing.assert_allclose(a, chunk, atol=1e-6)
    assert not np.allclose(a, b)  # the stream moves on within an episode
    policy.reset(seed=4)
    assert not np.allclose(policy.predict_action(big), a)

    from r900ssl.policies.base import load_policy

    path = policy.save(tmp_path / "dp.pt")
    again = load_policy(path, expect="diffusion")
    again.reset()
    np.testing.assert_allclose(
        again.predict_action({"top_rgb": obs["top_rgb"][0].numpy(), "proprio": obs["proprio"][0].numpy()}),
        chunk,
        atol=1e-6,
    )


def test_action_normaliser_must_be_minmax():
    from r900ssl.policies.normalize import Normalizer

    batch = fixed_batch(2)
    gaussian = Normalizer.fit(
        {"action": batch["action"], "proprio": batch["obs"]["proprio"]}, mode="gaussian"
    )
    with pytest.raises(ConfigError, match="needs the 'minmax' action normaliser"):
        tiny_policy().set_normalizer(gaussian)


def test_bad_configuration_names_the_value():
    with pytest.raises(ConfigError, match="n_action_steps=16 does not fit"):
        tiny_policy(n_action_steps=16)
    with pytest.raises(ConfigError, match="horizon 15 must be a multiple of 2"):
        tiny_policy(horizon=15)
    with pytest.raises(ConfigError, match=r"unknown diffusion option 'horizn'; choices: action_dim, .*, horizon, "):
        tiny_policy(horizn=16)
    with pytest.raises(ConfigError, match="unknown sampler 'dpm'"):
        tiny_policy(sampler="dpm")


def test_pe_evaluation_uses_the_batched_chunks():
    from r900ssl.policies.dataset import DemoEpisode
    from r900ssl.policies.pe import evaluate_pe, pe_dataset

    g = np.random.default_rng(0)
    n = 12
    episode = DemoEpisode(path="memory", name="e0", proprio=g.random((n, 5), np.float32),
                          actions=g.random((n, 5), np.float32),
                          frames=g.integers(0, 256, (n, 64, 64, 3), dtype=np.uint8))  # fmt: skip
    policy = tiny_policy(sampler="ddim", num_inference_steps=2).eval()
    dataset = pe_dataset(policy, [episode])
    policy.set_normalizer(dataset.get_normalizer())
    batch = next(iter(torch.utils.data.DataLoader(dataset, batch_size=3)))
    assert policy.predict_action_batch(batch["obs"]).shape == (3, 8, 5)
    result = evaluate_pe(policy, dataset, batch_size=6)
    assert np.isfinite(result["pe"]) and result["pe"] > 0


def test_image_feature_goes_through_relu_and_pixels_span_minus_one_to_one():
    policy = tiny_policy().eval()
    enc = policy.obs_encoder
    white = torch.full((1, 64, 64, 3), 255, dtype=torch.uint8)
    black = torch.zeros((1, 64, 64, 3), dtype=torch.uint8)
    assert enc.normalize_pixels(white).min().item() == 1.0 and enc.normalize_pixels(black).max().item() == -1.0
    images = torch.randint(0, 256, (6, 64, 64, 3), dtype=torch.uint8)
    feat = enc.encode_pixels(enc.normalize_pixels(images))
    assert feat.min() >= 0 and (feat == 0).any()  # ReLU: the reference's ObservationEncoder activation
    raw = tiny_policy(feature_activation="none", pixel_norm="encoder").eval().obs_encoder
    pixels = raw.normalize_pixels(images)
    assert pixels.min() < -1.5  # ImageNet statistics, not the [-1, 1] range
    assert (raw.encode_pixels(pixels) < 0).any()
    with pytest.raises(ConfigError, match="unknown pixel_norm 'imagenet'; choices: range, encoder"):
        tiny_policy(pixel_norm="imagenet")
