"""BC-GMM with action_frame=relative: the mixture models the move from the current pose on relative_dims."""

import numpy as np
import pytest
import torch

from r900ssl.errors import ConfigError, DataError
from r900ssl.policies import build_policy
from r900ssl.policies.base import load_policy
from r900ssl.policies.dataset import relative_actions
from r900ssl.policies.gmm import gmm_mode, gmm_nll
from r900ssl.policies.normalize import FieldNormalizer, Normalizer

ENC = {"name": "resnet_tiny", "checkpoint": None, "freeze": True}


def _fitted_normalizer(actions, proprio, feat_dim):
    norm = Normalizer.fit({"action": torch.as_tensor(actions), "proprio": torch.as_tensor(proprio),
                           "action_relative": torch.as_tensor(relative_actions(actions, proprio))})
    norm.fields["feature"] = FieldNormalizer.fit(torch.randn(50, feat_dim), mode="gaussian")
    return norm


def _data(n=64, seed=0):
    rng = np.random.default_rng(seed)
    proprio = rng.uniform(-0.05, 0.05, (n, 5)).astype(np.float32)
    actions = proprio + rng.normal(0, 0.004, (n, 5)).astype(np.float32)
    actions[:, 4] = rng.uniform(0, 1, n)
    return actions, proprio


def test_relative_actions_subtracts_the_shared_dimensions():
    a = np.array([[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]], np.float32)
    p = np.array([[0.5, 0.5, 0.5, 0.5]], np.float32)
    assert relative_actions(a, p).tolist() == [[0.5, 1.5, 2.5, 3.5, 5.0, 6.0]]
    assert a[0, 0] == 1.0  # input untouched


def test_training_nll_and_action_are_in_the_relative_frame():
    torch.manual_seed(0)
    pol = build_policy("bc_gmm", encoder=ENC, hidden_dims=[16], action_frame="relative", eval_sampling="mode")
    actions, proprio = _data()
    pol.set_normalizer(_fitted_normalizer(actions, proprio, pol.feature_dim))
    feats = torch.randn(8, 1, pol.feature_dim)
    obs = {"feature": feats, "proprio": torch.as_tensor(proprio[:8, None])}
    act = torch.as_tensor(actions[:8, None])
    # Direct transcription: target = action - proprio on x, y, z, yaw; gripper as is; min-max scaled.
    target = act[:, 0].clone()
    target[:, :4] -= obs["proprio"][:, 0, :4]
    rel = relative_actions(actions, proprio)
    lo = np.concatenate([rel[:, :4].min(0), actions[:, 4:].min(0)])
    hi = np.concatenate([rel[:, :4].max(0), actions[:, 4:].max(0)])
    scaled = (target - torch.as_tensor((hi + lo) / 2)) / torch.as_tensor((hi - lo) / 2)
    means, stds, logits = pol.mixture(obs)
    expected = gmm_nll(means, stds, logits, scaled.float()).mean()
    out = pol.training_step({"obs": obs, "action": act}, 0)
    assert out["loss"].item() == pytest.approx(expected.item(), rel=1e-5)
    # Inference adds the current pose back on the relative dimensions only.
    pol.eval()
    pred = pol.predict_action_batch(obs)[:, 0]
    mode = gmm_mode(means, logits) * torch.as_tensor((hi - lo) / 2) + torch.as_tensor((hi + lo) / 2)
    assert torch.allclose(pred[:, :4], mode[:, :4] + obs["proprio"][:, 0, :4], atol=1e-5)
    assert torch.allclose(pred[:, 4], mode[:, 4], atol=1e-5)


def test_absolute_frame_is_unchanged_by_the_option():
    torch.manual_seed(0)
    a = build_policy("bc_gmm", encoder=ENC, hidden_dims=[16])
    assert "target" not in a.normalizer.fields  # old checkpoints keep loading
    assert a.config["action_frame"] == "absolute"


def test_relative_checkpoint_round_trip(tmp_path):
    torch.manual_seed(0)
    pol = build_policy("bc_gmm", encoder=ENC, hidden_dims=[16], action_frame="relative", eval_sampling="mode")
    actions, proprio = _data()
    pol.set_normalizer(_fitted_normalizer(actions, proprio, pol.feature_dim))
    pol.save(tmp_path / "p.pt")
    back = load_policy(tmp_path / "p.pt")
    obs = {"top_rgb": np.zeros((1, 64, 64, 3), np.uint8), "proprio": proprio[:1]}
    pol.eval()
    assert np.allclose(pol.predict_action(obs), back.predict_action(obs), atol=1e-6)


def test_bad_relative_settings_are_one_line_errors():
    with pytest.raises(ConfigError, match=r"unknown action_frame 'delta'; choices: absolute, relative"):
        build_policy("bc_gmm", encoder=ENC, action_frame="delta")
    with pytest.raises(ConfigError, match=r"relative_dims \[4, 7\] must be .* 0\.\.4"):
        build_policy("bc_gmm", encoder=ENC, action_frame="relative", relative_dims=[4, 7])
    pol = build_policy("bc_gmm", encoder=ENC, action_frame="relative")
    actions, proprio = _data()
    plain = Normalizer.fit({"action": torch.as_tensor(actions), "proprio": torch.as_tensor(proprio)})
    with pytest.raises(DataError, match="action_relative"):
        pol.set_normalizer(plain)
