"""Frozen means requires_grad=False AND eval mode: BatchNorm statistics must not move in training."""

import torch

from r900ssl.policies import build_policy
from r900ssl.policies.frozen import weights_fingerprint


def _batch(n=4):
    g = torch.Generator().manual_seed(0)
    return {"obs": {"top_rgb": torch.randint(0, 255, (n, 1, 64, 64, 3), dtype=torch.uint8, generator=g),
                    "proprio": torch.rand(n, 1, 5, generator=g)},
            "action": torch.rand(n, 1, 5, generator=g)}


def _bn_stats(module):
    return {k: v.clone() for k, v in module.state_dict().items() if "running" in k or "num_batches" in k}


def _policy(freeze):
    return build_policy("bc_gmm", encoder={"name": "resnet_tiny", "freeze": freeze}, hidden_dims=[16])


def test_frozen_encoder_keeps_eval_mode_and_batchnorm_stats_through_training():
    policy = _policy(freeze=True)
    policy.train()  # the trainer puts the whole policy in train mode
    assert policy.training and not policy.encoder.encoder.training
    assert not any(m.training for m in policy.encoder.encoder.modules())
    assert not any(p.requires_grad for p in policy.encoder.parameters())
    before = _bn_stats(policy.encoder)
    assert before, "resnet_tiny has BatchNorm layers"
    weights = weights_fingerprint(policy.encoder)
    opt = torch.optim.Adam([p for p in policy.parameters() if p.requires_grad], lr=1e-2)
    for step in range(3):
        loss = policy.training_step(_batch(), step)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    after = _bn_stats(policy.encoder)
    assert all(torch.equal(before[k], after[k]) for k in before)
    assert weights_fingerprint(policy.encoder) == weights
    assert any(p.requires_grad for p in policy.head.parameters())


def test_fine_tuned_encoder_trains_and_updates_batchnorm():
    policy = _policy(freeze=False)
    policy.train()
    assert policy.encoder.encoder.training
    before = _bn_stats(policy.encoder)
    loss = policy.training_step(_batch(), 0)["loss"]
    loss.backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in policy.encoder.parameters())
    after = _bn_stats(policy.encoder)
    assert any(not torch.equal(before[k], after[k]) for k in before)


def test_frozen_encoder_still_passes_gradients_to_its_input():
    # saliency (FullGrad) needs d(output)/d(input) through a frozen encoder
    policy = _policy(freeze=True)
    x = policy.encoder.preprocess(torch.zeros(1, 64, 64, 3, dtype=torch.uint8)).requires_grad_(True)
    policy.encoder(x).sum().backward()
    assert x.grad is not None and x.grad.abs().sum() > 0
