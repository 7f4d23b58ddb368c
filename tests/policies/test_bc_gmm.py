"""BC-GMM: the mixture likelihood against torch.distributions, the head, checkpoints, bad input."""

import math

import numpy as np
import pytest
import torch
import torch.distributions as D

from r900ssl.errors import ConfigError, DataError, R900Error
from r900ssl.policies import build_policy
from r900ssl.policies.base import load_policy
from r900ssl.policies.gmm import gmm_log_prob, gmm_mode, gmm_nll, gmm_sample, gmm_scales
from r900ssl.policies.normalize import Normalizer

ENC = {"name": "resnet_tiny", "checkpoint": None, "freeze": True}


def _mixture(b=4, k=5, d=5, seed=0):
    g = torch.Generator().manual_seed(seed)
    return (torch.randn(b, k, d, generator=g), torch.randn(b, k, d, generator=g), torch.randn(b, k, generator=g),
            torch.randn(b, d, generator=g))


def test_log_prob_matches_mixture_same_family():
    means, raw, logits, x = _mixture()
    scales = gmm_scales(raw)
    ref = D.MixtureSameFamily(D.Categorical(logits=logits), D.Independent(D.Normal(means, scales), 1))
    assert torch.allclose(gmm_log_prob(means, scales, logits, x), ref.log_prob(x), atol=1e-5)


def test_log_prob_matches_the_formula_written_out():
    means, raw, logits, x = _mixture(b=1, k=2, d=2)
    s = torch.nn.functional.softplus(raw) + 1e-4
    w = torch.softmax(logits, -1)[0]
    dens = 0.0
    for k in range(2):
        comp = 1.0
        for d in range(2):
            z = (x[0, d] - means[0, k, d]) / s[0, k, d]
            comp *= math.exp(-0.5 * z.item() ** 2) / (s[0, k, d].item() * math.sqrt(2 * math.pi))
        dens += w[k].item() * comp
    assert gmm_nll(means, s, logits, x).item() == pytest.approx(-math.log(dens), rel=1e-5)


def test_scales_have_min_std_and_nll_can_go_negative():
    assert gmm_scales(torch.tensor([-1e3])).item() == pytest.approx(1e-4)
    means = torch.zeros(1, 1, 5)
    tight = gmm_nll(means, torch.full((1, 1, 5), 1e-3), torch.zeros(1, 1), torch.zeros(1, 5))
    assert tight.item() < 0  # a sharp density at the target: negative NLL is expected


def test_mode_and_low_noise_sample():
    means = torch.tensor([[[0.0] * 5, [1.0] * 5]])
    logits = torch.tensor([[0.0, 5.0]])
    assert torch.equal(gmm_mode(means, logits), torch.ones(1, 5))
    g = torch.Generator().manual_seed(0)
    draws = torch.stack([gmm_sample(means, torch.full_like(means, 1e-4), logits, g) for _ in range(400)])
    near_one = (draws - 1).abs().max(-1).values < 1e-3
    assert 0.95 < near_one.float().mean() < 1.0  # softmax([0,5]) = 0.993 / 0.007


def _policy(**kw):
    kw.setdefault("hidden_dims", [32])
    return build_policy("bc_gmm", encoder=dict(ENC), **kw)


def test_head_shapes_and_training_step_logs_nll_and_pe():
    policy = _policy()
    assert policy.n_obs_steps == 1 and policy.n_action_steps == 1
    batch = {"obs": {"top_rgb": torch.zeros(3, 1, 32, 32, 3, dtype=torch.uint8), "proprio": torch.zeros(3, 1, 5)},
             "action": torch.zeros(3, 1, 5)}
    out = policy.training_step(batch, 0)
    assert set(out) == {"loss", "nll", "pe"} and out["loss"].requires_grad
    out["loss"].backward()
    assert all(p.grad is None for p in policy.encoder.parameters())  # frozen: nothing flows into it
    act = policy.predict_action({"top_rgb": np.zeros((1, 32, 32, 3), np.uint8), "proprio": np.zeros((1, 5), np.float32)})
    assert act.shape == (1, 5) and act.dtype == np.float32


def test_checkpoint_round_trip_keeps_normalizer_and_outputs(tmp_path):
    policy = _policy(eval_sampling="mode")
    policy.set_normalizer(Normalizer.fit({"action": torch.rand(50, 5) * 0.1, "proprio": torch.rand(50, 5)}))
    path = policy.save(tmp_path / "p.pt", meta={"steps": 3})
    loaded = load_policy(path, expect="bc_gmm")
    obs = {"top_rgb": np.random.default_rng(0).integers(0, 255, (1, 64, 64, 3), dtype=np.uint8),
           "proprio": np.ones((1, 5), np.float32)}
    np.testing.assert_allclose(loaded.predict_action(obs), policy.predict_action(obs), atol=1e-6)
    assert loaded.normalizer.is_fitted and loaded.checkpoint_meta == {"steps": 3}
    assert torch.load(path, weights_only=True)["config"]["num_modes"] == 5


def test_checkpoint_of_another_architecture_is_one_line(tmp_path):
    path = _policy(hidden_dims=[32]).save(tmp_path / "p.pt")
    other = _policy(hidden_dims=[16])
    with pytest.raises(R900Error, match=r"parameter 'head.trunk.0.weight' expected shape \(16, 133\), found \(32, 133\)"):
        other.load_weights(torch.load(path, weights_only=True)["state_dict"], source="p.pt")
    with pytest.raises(R900Error, match="holds a 'bc_gmm' policy; expected 'diffusion'"):
        load_policy(path, expect="diffusion")
    torch.save({"model": {}}, tmp_path / "enc.pt")
    with pytest.raises(R900Error, match="is not a policy checkpoint: expected format 'r900ssl.policy/1'"):
        load_policy(tmp_path / "enc.pt")


def test_feature_size_mismatch_is_one_line():
    with pytest.raises(ConfigError, match="encoder 'resnet_tiny' gives 128-d features; the head expects feature_dim=384"):
        _policy(feature_dim=384)
    policy = _policy()
    batch = {"obs": {"feature": torch.zeros(2, 1, 384), "proprio": torch.zeros(2, 1, 5)}, "action": torch.zeros(2, 1, 5)}
    with pytest.raises(DataError, match="cached features have size 384; the head expects feature_dim=128"):
        policy.training_step(batch, 0)


def test_bad_observation_is_one_line():
    policy = _policy()
    with pytest.raises(DataError, match=r"proprio must be \(1, 5\); found shape \(1, 4\)"):
        policy.predict_action({"top_rgb": np.zeros((1, 8, 8, 3), np.uint8), "proprio": np.zeros((1, 4), np.float32)})


def test_ema_tracks_the_trained_head_and_the_rollout_acts_with_it(tmp_path):
    from r900ssl.engine.ema import ema_decay

    policy = _policy(eval_sampling="mode", use_ema=True, ema_power=0.75)
    policy.set_normalizer(Normalizer.fit({"action": torch.rand(50, 5) * 0.1, "proprio": torch.rand(50, 5)}))
    assert not any(p.requires_grad for p in policy.ema.parameters())
    trained = {id(p) for g in policy.param_groups(0.0) for p in g["params"]}
    assert not trained & {id(p) for p in policy.ema.parameters()}  # the optimiser never sees the copy
    batch = {"obs": {"top_rgb": torch.zeros(3, 1, 32, 32, 3, dtype=torch.uint8), "proprio": torch.rand(3, 1, 5)},
             "action": torch.rand(3, 1, 5) * 0.1}
    opt = torch.optim.Adam([p for g in policy.param_groups(0.0) for p in g["params"]], lr=1e-2)
    expected = [p.detach().clone() for p in policy.head.parameters()]
    for step in range(5):  # the EMA recurrence by hand, beside the policy's own
        policy.training_step(batch, step)["loss"].backward()
        opt.step()
        opt.zero_grad()
        policy.on_step_end(step, 5)
        d = ema_decay(step, power=0.75)
        expected = [d * e + (1 - d) * p.detach() for e, p in zip(expected, policy.head.parameters())]
    for e, p in zip(expected, policy.ema["head"].parameters()):
        torch.testing.assert_close(p, e)
    assert int(policy.ema_updates) == 5
    assert not all(torch.equal(a, b) for a, b in zip(policy.ema["head"].parameters(), policy.head.parameters()))
    obs = {"top_rgb": np.zeros((1, 32, 32, 3), np.uint8), "proprio": np.full((1, 5), 0.5, np.float32)}
    tensors = {"top_rgb": torch.zeros(1, 1, 32, 32, 3, dtype=torch.uint8), "proprio": torch.full((1, 1, 5), 0.5)}
    with torch.no_grad():
        ema_means, _, ema_logits = policy.mixture(tensors, inference=True)
        own_means, _, _ = policy.mixture(tensors)
    assert not torch.allclose(ema_means, own_means)
    acted = policy.predict_action(obs)
    by_ema = policy.target_to_action(policy._target_field().unnormalize(gmm_mode(ema_means, ema_logits)), tensors["proprio"][:, -1])
    np.testing.assert_allclose(acted, by_ema.numpy(), atol=1e-6)
    loaded = load_policy(policy.save(tmp_path / "p.pt"), expect="bc_gmm")  # the copy is in the checkpoint
    np.testing.assert_allclose(loaded.predict_action(obs), acted, atol=1e-6)
    assert not hasattr(_policy(), "ema")  # off by default: the paper's (and robomimic's) BC has none
    with pytest.raises(ConfigError, match=r"^ema_power=0, expected a number in \(0, 1\]$"):
        _policy(use_ema=True, ema_power=0)


def test_proprio_noise_disturbs_the_proprio_the_head_trains_on_and_only_while_training():
    """The head sees the demonstrated proprio plus N(0, proprio_noise) per dimension in training; a rollout
    (eval mode) and a policy without noise see it as it is."""
    seen = []
    policy = _policy(proprio_noise=[0.01, 0.0, 0.0, 0.0, 0.5], feature_norm=False)
    original = policy.mixture
    policy.mixture = lambda obs, inference=False: (seen.append(torch.as_tensor(obs["proprio"]).clone()), original(obs, inference))[1]
    batch = {"obs": {"top_rgb": torch.zeros(256, 1, 32, 32, 3, dtype=torch.uint8), "proprio": torch.zeros(256, 1, 5)},
             "action": torch.zeros(256, 1, 5)}
    torch.manual_seed(0)
    policy.train().training_step(batch, 0)
    std = seen[-1][:, 0].std(0)
    assert std[0] == pytest.approx(0.01, rel=0.2) and std[4] == pytest.approx(0.5, rel=0.2)
    assert torch.equal(std[1:4], torch.zeros(3))
    policy.eval().training_step(batch, 0)
    assert torch.equal(seen[-1], batch["obs"]["proprio"])
    assert policy.config["proprio_noise"] == [0.01, 0.0, 0.0, 0.0, 0.5]
    assert _policy(proprio_noise=0.002).config["proprio_noise"] == [0.002] * 5


@pytest.mark.parametrize("noise", [-0.001, [0.001, 0.001]])
def test_a_bad_proprio_noise_is_one_line(noise):
    with pytest.raises(ConfigError, match=r"proprio_noise .*: expected one std >= 0 or 5 of them \(env units\)"):
        _policy(proprio_noise=noise)
