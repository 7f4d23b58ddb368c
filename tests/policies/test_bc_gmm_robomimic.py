"""BC-GMM against a direct transcription of robomimic's ``GMMActorNetwork.forward_train`` (same weights).

robomimic (``models/policy_nets.py``), for ``use_tanh=False`` (BC-GMM's default):

    means = tanh(out["mean"]); scales = softplus(out["scale"]) + min_std     (training)
    scales = ones_like(means) * 1e-4                                          (low_noise_eval, eval mode)
    dist = MixtureSameFamily(Categorical(logits), Independent(Normal(means, scales), 1))
"""

import torch
import torch.distributions as D
import torch.nn.functional as F

from r900ssl.policies import build_policy
from r900ssl.policies.normalize import Normalizer

ENC = {"name": "resnet_tiny", "checkpoint": None, "freeze": True}


def robomimic_forward_train(head, x, min_std, low_noise_eval, training):
    """robomimic's GMMActorNetwork.forward_train on the MLP outputs of ``head`` (use_tanh=False)."""
    h = head.trunk(x)
    b = x.shape[0]
    means = head.mean(h).view(b, head.num_modes, head.action_dim)
    scales = head.scale(h).view(b, head.num_modes, head.action_dim)
    logits = head.logits(h)
    means = torch.tanh(means)
    if low_noise_eval and not training:
        scales = torch.ones_like(means) * 1e-4
    else:
        scales = F.softplus(scales) + min_std
    component = D.Independent(D.Normal(loc=means, scale=scales), 1)
    return D.MixtureSameFamily(mixture_distribution=D.Categorical(logits=logits), component_distribution=component)


def _policy(**kw):
    torch.manual_seed(0)
    policy = build_policy("bc_gmm", encoder=ENC, hidden_dims=[32, 32], **kw)
    g = torch.Generator().manual_seed(1)
    norm = Normalizer.fit({"action": torch.rand(50, 5, generator=g), "proprio": torch.rand(50, 5, generator=g)})
    policy.set_normalizer(norm)
    with torch.no_grad():  # large mean outputs, so that the squashing matters
        policy.head.mean.weight.mul_(40.0)
    return policy


def _obs(policy, b=6):
    g = torch.Generator().manual_seed(2)
    return {"feature": torch.randn(b, 1, policy.feature_dim, generator=g),
            "proprio": torch.rand(b, 1, 5, generator=g)}


def _head_input(policy, obs):
    feat = obs["feature"][:, -1]
    return torch.cat([feat, policy.normalizer["proprio"].normalize(obs["proprio"][:, -1])], dim=-1)


def test_log_prob_equals_robomimic_forward_train():
    policy = _policy()
    obs = _obs(policy)
    means, stds, logits = policy.mixture(obs)
    assert means.abs().max() <= 1.0 and means.abs().max() > 0.9  # squashed, and saturating here
    ref = robomimic_forward_train(policy.head, _head_input(policy, obs), policy.min_std, True, training=True)
    target = torch.rand(obs["proprio"].shape[0], 5) * 2 - 1
    ours = D.MixtureSameFamily(D.Categorical(logits=logits), D.Independent(D.Normal(means, stds), 1))
    assert torch.allclose(ours.log_prob(target), ref.log_prob(target), atol=1e-5)
    action = policy.normalizer["action"].unnormalize(target)
    loss = policy.training_step({"obs": obs, "action": action[:, None]}, 0)["nll"]
    assert torch.allclose(loss, -ref.log_prob(target).mean(), atol=1e-4)


def test_low_noise_action_equals_robomimic_sample():
    policy = _policy(num_modes=1)  # one component: the draw differs only by the 1e-4 noise
    obs = _obs(policy)
    policy.eval()
    ref = robomimic_forward_train(policy.head, _head_input(policy, obs), policy.min_std, True, training=False)
    assert torch.allclose(ref.component_distribution.base_dist.scale, torch.full((6, 1, 5), 1e-4))
    ours = policy.normalizer["action"].normalize(policy.predict_action_batch(obs)[:, 0])
    assert (ours - ref.sample()).abs().max() < 1e-3


def test_low_noise_action_is_one_of_the_squashed_component_means():
    policy = _policy(num_modes=5)
    obs = _obs(policy)
    policy.eval()
    ref = robomimic_forward_train(policy.head, _head_input(policy, obs), policy.min_std, True, training=False)
    ref_means = ref.component_distribution.base_dist.loc  # (B, K, D)
    ours = policy.normalizer["action"].normalize(policy.predict_action_batch(obs)[:, 0])
    nearest = (ref_means - ours[:, None]).abs().max(-1).values.min(-1).values
    assert nearest.max() < 1e-3


def test_mean_activation_none_leaves_means_unbounded():
    policy = _policy(mean_activation="none")
    means, _, _ = policy.mixture(_obs(policy))
    assert means.abs().max() > 1.5
