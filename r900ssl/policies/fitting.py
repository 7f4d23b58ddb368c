"""The one training path of a policy head: demonstrations -> windows -> normaliser -> Trainer.

``python -m r900ssl.train_policy`` (Paradigm II, the study) and the data-collection stages (Paradigm I,
``r900ssl.collect.training``) both train a built head with these two functions::

    train_set, val_set, info = prepare_training_data(policy, demos, DemoOptions(val_fraction=0.1))
    fit_policy(policy, train_set, TrainerConfig(...), run_dir, seed=0)

:func:`prepare_training_data` windows the demonstrations with the head's own ``horizon`` and
``n_obs_steps`` (``DemoDataset``), replaces the frames by per-frame encoder features computed once when
the head ``supports_cached_features`` (on disk in a ``FeatureCache`` or in memory), splits by episode
and installs the normaliser fitted on the training episodes. :func:`fit_policy` runs the one
``Trainer`` on ``RandomBatches`` of the training windows (stacked tensors for cached features).
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from r900ssl.policies.base import Policy
from r900ssl.policies.dataset import DemoDataset, DemoEpisode

log = logging.getLogger("r900ssl.policies.fitting")


@dataclass(frozen=True)
class DemoOptions:
    """How demonstrations become training windows; the defaults are ``r900ssl/configs/train_policy.yaml``'s.

    ``skip_idle=None`` decides from the head: on for a one-step policy (BC-GMM), which cannot tell a
    pause from the moment it ends, off for a head with a history. ``feature_cache_dir=None`` keeps
    cached features in memory only; ``cache_features=False`` trains on frames even when the head could
    use cached features.
    """

    camera: str = "top"
    image_size: int | None = None  # resize frames on loading; None = as stored (encoders resize)
    only_success: bool = True
    skip_idle: bool | None = None
    until_success: bool = False
    val_fraction: float = 0.1
    split_seed: int = 0
    max_episodes: int | None = None
    cache_features: bool = True
    feature_cache_dir: str | os.PathLike | None = None
    feature_batch_size: int = 64
    fmt: str = "auto"  # auto | r900 | lerobot | robomimic (r900ssl.data.formats)
    keys: dict[str, Any] | None = None  # LeRobot / robomimic key map


def skips_idle_steps(policy: Policy, skip_idle: bool | None) -> bool:
    """``skip_idle`` as given, or (``None``) on exactly for one-step, one-action heads."""
    if skip_idle is not None:
        return bool(skip_idle)
    return int(policy.n_obs_steps) == 1 and int(policy.n_action_steps) == 1


def prepare_training_data(
    policy: Policy,
    episodes: str | os.PathLike | Iterable[str | os.PathLike] | Sequence[DemoEpisode],
    options: DemoOptions | None = None,
) -> tuple[DemoDataset, DemoDataset | None, dict[str, Any]]:
    """(train set, validation set or None, info) for ``policy``; installs the fitted normaliser on it."""
    options = options or DemoOptions()
    n_obs, n_act = int(policy.n_obs_steps), int(policy.n_action_steps)
    skip_idle = skips_idle_steps(policy, options.skip_idle)
    full = DemoDataset(episodes, n_obs_steps=n_obs, horizon=int(policy.horizon), camera=options.camera,
                       image_size=options.image_size, pad_after=n_act - 1, only_success=options.only_success,
                       skip_idle=skip_idle, fmt=options.fmt, keys=options.keys,
                       until_success=options.until_success)
    if options.max_episodes:
        full = full.subset(range(min(int(options.max_episodes), len(full.episodes))))
    info: dict[str, Any] = {"n_episodes": len(full.episodes), "frame_size": None, "cached_features": False,
                            "skip_idle_steps": skip_idle, "until_success": bool(options.until_success)}
    if policy.supports_cached_features and options.cache_features:
        info.update(cached_features=True, **_attach_features(policy, full, options))
    train_set, val_set = full.split(float(options.val_fraction), seed=int(options.split_seed))
    # After the features: the normaliser then also standardises them.
    policy.set_normalizer(train_set.get_normalizer(policy.config.get("normalizer_mode", "minmax")))
    info.update(n_train_episodes=len(train_set.episodes), n_val_episodes=len(val_set.episodes) if val_set else 0,
                n_train_windows=len(train_set))
    first = full.episodes[0]
    info["frame_size"] = int(first.frames.shape[1]) if first.frames is not None else _frame_size(full)
    return train_set, val_set, info


def _attach_features(policy: Policy, dataset: DemoDataset, options: DemoOptions) -> dict[str, Any]:
    """Encode every frame once (a frozen encoder sees each frame the same way every step) and attach it."""
    from r900ssl.policies.features import FeatureCache, compute_features

    t0 = time.perf_counter()
    if options.feature_cache_dir is None:
        hit, where = None, "in memory"
        dataset.attach_features(compute_features(policy.encoder, dataset, options.feature_batch_size))
    else:
        cache = FeatureCache(options.feature_cache_dir, batch_size=options.feature_batch_size)
        dataset.attach_features(cache.get(policy.encoder, dataset))
        hit, where = cache.last_hit, str(cache.dir)
    took = round(time.perf_counter() - t0, 2)
    log.info("features %s in %.1f s (%s)", "loaded" if hit else "computed", took, where)
    return {"cache_hit": hit, "cache_s": took}


def _frame_size(ds: DemoDataset) -> int | None:
    from r900ssl.data.episodes import EpisodeReader

    ep = ds.episodes[0]
    try:
        return int(EpisodeReader(ep.path).frame(ep.name, 0, camera=ds.camera).shape[0])
    except Exception:  # noqa: BLE001 - informative only
        return None


def fit_policy(
    policy: Policy,
    train_set: DemoDataset,
    trainer_config,
    run_dir: str | os.PathLike,
    seed: int,
    num_workers: int = 0,
    on_log: Callable[[int, dict[str, float]], dict[str, float] | None] | None = None,
) -> dict[str, Any]:
    """Train ``policy`` on ``train_set`` with the one ``Trainer`` (checkpoints and resume in ``run_dir``);
    returns the trainer's final metrics (``step`` included). ``seed`` seeds the batch stream."""
    from r900ssl.engine.trainer import Trainer
    from r900ssl.policies.dataset import RandomBatches

    batches = RandomBatches(train_set, int(trainer_config.batch_size), seed=int(seed), num_workers=int(num_workers))
    return Trainer(policy, trainer_config, Path(run_dir), batches, on_log=on_log).fit()
