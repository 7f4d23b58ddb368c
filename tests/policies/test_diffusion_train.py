"""Diffusion Policy through python -m r900ssl.train_policy (Hydra config, one Trainer, policy.pt)."""

import numpy as np
import torch
from hydra import compose, initialize_config_dir

from r900ssl.cli import CONFIG_DIR


def _episodes(path, n_episodes=2, n=20, size=64):
    from r900ssl.data.episodes import Episode, EpisodeWriter

    g = np.random.default_rng(0)
    with EpisodeWriter(path) as w:
        for e in range(n_episodes):
            w.write(Episode(name=f"ep{e}", top_rgb=g.integers(0, 256, (n, size, size, 3), dtype=np.uint8),
                            proprio=g.random((n, 5), dtype=np.float32), actions=g.random((n, 5), dtype=np.float32),
                            attrs={"success": True, "task": "stack_extended", "subtask": "full", "stage": "demo",
                                   "seed": e, "green_start": [0.0, 0.0, 0.005], "red_start": [0.03, 0.0, 0.005]}))  # fmt: skip
    return path


def test_train_policy_diffusion_tiny_writes_a_loadable_policy(tmp_path):
    from r900ssl.policies.base import load_policy
    from r900ssl.policies.train import train

    demos = _episodes(tmp_path / "demos.hdf5")
    with initialize_config_dir(CONFIG_DIR, version_base=None):
        cfg = compose("train_policy", overrides=[
            "policy=diffusion_tiny", f"data.episodes={demos}", f"run_dir={tmp_path / 'run'}", "device=cpu",
            "trainer.max_steps=3", "trainer.log_every=1", "trainer.progress=false", "data.val_fraction=0.5",
            "policy.sampler=ddim", "policy.num_inference_steps=2",
        ])  # fmt: skip
    assert cfg.trainer.optimizer == "adamw" and cfg.trainer.schedule == "cosine"
    assert tuple(cfg.trainer.betas) == (0.95, 0.999)
    summary = train(cfg)
    assert summary["steps"] == 3 and np.isfinite(summary["val_pe"]["pe"])
    policy = load_policy(tmp_path / "run" / "policy.pt", expect="diffusion")
    assert int(policy.ema_updates) == 3  # the trainer's on_step_end drove the EMA
    assert policy.predict_action({"top_rgb": np.zeros((2, 64, 64, 3), np.uint8),
                                  "proprio": np.zeros((2, 5), np.float32)}).shape == (8, 5)  # fmt: skip
    assert torch.all(policy.normalizer["action"].scale > 0)


def test_default_config_is_the_original_hybrid():
    with initialize_config_dir(CONFIG_DIR, version_base=None):
        cfg = compose("train_policy", overrides=["policy=diffusion", "data.episodes=x"])
    p = cfg.policy
    assert (p.horizon, p.n_obs_steps, p.n_action_steps) == (16, 2, 8)
    assert (p.num_train_timesteps, p.beta_schedule, p.sampler, p.num_inference_steps) == (
        100, "squaredcos_cap_v2", "ddpm", 100)  # fmt: skip
    assert list(p.down_dims) == [512, 1024, 2048] and (p.kernel_size, p.n_groups, p.step_embed_dim) == (
        5,
        8,
        128,
    )
    assert (p.ema_power, p.ema_inv_gamma, p.ema_max_value) == (0.75, 1.0, 0.9999)
    assert (p.encoder.name, p.encoder.freeze, p.group_norm, p.pool) == (
        "resnet18",
        False,
        True,
        "spatial_softmax",
    )
    t = cfg.trainer
    assert (t.lr, t.weight_decay, t.warmup_steps, t.batch_size) == (1e-4, 1e-6, 500, 64)


def test_encoder_group_swaps_the_vision_net(tmp_path):
    from r900ssl.policies.train import build_from_config

    demos = _episodes(tmp_path / "demos.hdf5")
    with initialize_config_dir(CONFIG_DIR, version_base=None):
        cfg = compose(
            "train_policy", overrides=["policy=diffusion_tiny", "encoder=vit_tiny", f"data.episodes={demos}"]
        )
    policy, train_set, _, _ = build_from_config(cfg)
    assert policy.config["encoder"]["name"] == "vit_tiny" and policy.config["encoder"]["freeze"] is False
    assert policy.obs_encoder.crop.crop == 56  # whole 8-px patches
    assert train_set.horizon == 16 and train_set.n_obs_steps == 2
