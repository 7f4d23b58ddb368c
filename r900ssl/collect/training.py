"""Training a stage's data-collection policy pi_i (paper Sec. IV-A step 1, "Policy Update").

A thin adapter over the one training path (:mod:`r900ssl.policies.fitting`, as ``train_policy``): the
stage's head (BC-GMM by default) on the stage's training episodes, through the one trainer, which
checkpoints to ``stages/<S>/train/checkpoints/last.pt`` and resumes an interrupted training. The
finished policy is written atomically to ``stages/<S>/policy.pt``.
"""

from __future__ import annotations

import os
from pathlib import Path

import torch

from r900ssl.errors import ConfigError
from r900ssl.io import to_plain

OPTIONS = ("camera", "kwargs", "name", "trainer", "val_fraction")


def train_stage_policy(
    episodes: list[str], out_path: str | os.PathLike, train_dir: str | os.PathLike, cfg
) -> Path:
    """Train ``cfg.name`` (default ``bc_gmm``) on ``episodes`` (episode files) and save it to ``out_path``."""
    from r900ssl.engine.trainer import TrainerConfig
    from r900ssl.policies import build_policy
    from r900ssl.policies.fitting import DemoOptions, fit_policy, prepare_training_data

    cfg = to_plain(cfg or {})
    unknown = sorted(set(cfg) - set(OPTIONS))
    if unknown:
        raise ConfigError(f"unknown policy option {unknown[0]!r}; choices: {', '.join(OPTIONS)}")
    tcfg = TrainerConfig.from_dict({"num_workers": 0, **dict(cfg.get("trainer") or {})})
    torch.manual_seed(tcfg.seed)  # the initial weights (and a random-init frozen encoder) are part of the run
    policy = build_policy(cfg.get("name", "bc_gmm"), **dict(cfg.get("kwargs") or {}))
    # The stage chose its training episodes (successes by the services' labels): train on all of them.
    # Cached features stay in memory: a stage trains once on its own episodes.
    options = DemoOptions(camera=str(cfg.get("camera", "top")), only_success=False,
                          val_fraction=float(cfg.get("val_fraction", 0.0)), feature_cache_dir=None)
    train_set, _, info = prepare_training_data(policy, episodes, options)
    fit_policy(policy, train_set, tcfg, train_dir, seed=tcfg.seed, num_workers=tcfg.num_workers)
    meta = {"episodes": [str(e) for e in episodes], "camera": options.camera, "steps": tcfg.max_steps,
            "windows": len(train_set), "skip_idle_steps": info["skip_idle_steps"],
            "cached_features": info["cached_features"]}
    return policy.eval().save(out_path, meta=meta)
