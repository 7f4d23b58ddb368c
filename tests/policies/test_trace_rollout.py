"""scripts/trace_rollout.py: one rollout, step by step, with the commanded moves the policy really sent."""

import json

import numpy as np
import pytest
import torch

from r900ssl.policies import build_policy
from r900ssl.policies.dataset import relative_actions
from r900ssl.policies.normalize import FieldNormalizer, Normalizer
from tests._helpers.scripts import load_script


def _load():
    return load_script("trace_rollout")


def _policy_file(tmp_path):
    torch.manual_seed(0)
    pol = build_policy("bc_gmm", encoder={"name": "resnet_tiny", "checkpoint": None, "freeze": True},
                       hidden_dims=[16], action_frame="relative", eval_sampling="mode")  # fmt: skip
    rng = np.random.default_rng(0)
    proprio = rng.uniform(-0.05, 0.05, (64, 5)).astype(np.float32)
    actions = proprio + rng.normal(0, 0.004, (64, 5)).astype(np.float32)
    norm = Normalizer.fit({"action": torch.as_tensor(actions), "proprio": torch.as_tensor(proprio),
                           "action_relative": torch.as_tensor(relative_actions(actions, proprio))})  # fmt: skip
    norm.fields["feature"] = FieldNormalizer.fit(torch.randn(50, pol.feature_dim), mode="gaussian")
    pol.set_normalizer(norm)
    return pol.save(tmp_path / "p.pt", meta={"camera": "bottom", "data_image_size": 64})


def test_the_trace_prints_every_nth_step_and_the_end(tmp_path, capsys, monkeypatch):
    mod = _load()
    path = _policy_file(tmp_path)
    rows = mod.trace(str(path), "stack_two_layer", seed=3, every=4, max_steps=10)
    assert [r["step"] for r in rows[:-1]] == [0, 4, 8] and rows[-1]["end_step"] == 10
    first = rows[0]
    assert first["hand_mm"][2] > 30 and not first["grasped"]  # the hand starts high, nothing held
    assert all(len(r["move_mm"]) == 3 and len(r["green_mm"]) == 3 for r in rows[:-1])
    # a second trace of the same policy and seed is the same rollout (mode sampling, seeded reset)
    assert mod.trace(str(path), "stack_two_layer", seed=3, every=4, max_steps=10) == rows
    monkeypatch.setattr("sys.argv", ["trace_rollout", "--policy", str(path), "--every", "0"])
    with pytest.raises(SystemExit, match="--every must be >= 1, got 0"):
        mod.main()
    monkeypatch.setattr("sys.argv", ["trace_rollout", "--policy", str(path), "--every", "5", "--max-steps", "5"])
    mod.main()
    printed = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert printed[0]["step"] == 0 and printed[-1]["end_step"] == 5
