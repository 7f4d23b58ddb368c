"""Training a stage's data-collection policy pi_i (paper Sec. IV-A step 1, "Policy Update").

The BC-GMM head (:mod:`r900ssl.policies.bc_gmm`) on the stage's training episodes
(:class:`r900ssl.policies.dataset.DemoDataset`), through the one trainer (:mod:`r900ssl.engine.trainer`),
which checkpoints to ``stages/<S>/train/checkpoints/last.pt`` and resumes an interrupted training.
The finished policy is written atomically to ``stages/<S>/policy.pt``.
"""

from __future__ import annotations

import os
from pathlib import Path

import torch

from r900ssl.errors import ConfigError
from r900ssl.io import to_plain


def _in_memory_batches(dataset, batch_size: int, seed: int):
    """Stage training sets are small (tens to hundreds of episodes): collate every window once and
    draw shuffled batches by indexing, instead of a DataLoader re-collating per sample and step."""
    from torch.utils.data import default_collate

    everything = default_collate([dataset[i] for i in range(len(dataset))])
    n = len(dataset)

    def take(tree, idx):
        if isinstance(tree, dict):
            return {k: take(v, idx) for k, v in tree.items()}
        return tree[idx]

    def batches():
        # An endless stream of shuffled epochs; the trainer restores its position on resume.
        gen = torch.Generator().manual_seed(seed)
        while True:
            order = torch.randperm(n, generator=gen)
            for start in range(0, n - min(batch_size, n) + 1, min(batch_size, n)):
                yield take(everything, order[start : start + batch_size])

    return batches


def train_stage_policy(
    episodes: list[str], out_path: str | os.PathLike, train_dir: str | os.PathLike, cfg
) -> Path:
    """Train ``cfg.name`` (default ``bc_gmm``) on ``episodes`` (episode files) and save it to ``out_path``."""
    from r900ssl.engine.trainer import Trainer, TrainerConfig
    from r900ssl.policies import build_policy
    from r900ssl.policies.dataset import DemoDataset

    cfg = to_plain(cfg or {})
    unknown = sorted(set(cfg) - {"name", "kwargs", "trainer", "val_fraction"})
    if unknown:
        raise ConfigError(
            f"unknown policy option {unknown[0]!r}; choices: kwargs, name, trainer, val_fraction"
        )
    tcfg = TrainerConfig.from_dict({"num_workers": 0, **dict(cfg.get("trainer") or {})})
    torch.manual_seed(tcfg.seed)  # the initial weights (and a random-init frozen encoder) are part of the run
    policy = build_policy(cfg.get("name", "bc_gmm"), **dict(cfg.get("kwargs") or {}))
    n_obs = int(getattr(policy, "n_obs_steps", 1))
    horizon = int(getattr(policy, "horizon", n_obs))
    dataset = DemoDataset(episodes, n_obs_steps=n_obs, horizon=horizon, image_size=policy.image_size)
    train_set, _ = dataset.split(float(cfg.get("val_fraction", 0.0)))
    if getattr(getattr(policy, "encoder", None), "frozen", False):
        # A frozen encoder sees each frame once: train the head on cached features (paper protocol).
        from r900ssl.policies.features import compute_features

        train_set.attach_features(compute_features(policy.encoder, train_set))
    # After the features: the normaliser then also standardises them (the policy package's protocol).
    policy.set_normalizer(train_set.get_normalizer(policy.config.get("normalizer_mode", "minmax")))
    batch_size = int(tcfg.batch_size)

    batches = _in_memory_batches(train_set, batch_size, tcfg.seed)
    Trainer(policy, tcfg, train_dir, batches).fit()
    meta = {"episodes": [str(e) for e in episodes], "steps": tcfg.max_steps, "windows": len(train_set)}
    return policy.eval().save(out_path, meta=meta)
