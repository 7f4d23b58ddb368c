"""Train a policy head from a composed ``train_policy`` config (``python -m r900ssl.train_policy``).

Builds the policy (``r900ssl.policies``: BC-GMM, Diffusion Policy) on its encoder, prepares and trains
it through the one training path (:mod:`r900ssl.policies.fitting`: ``DemoDataset`` windows, frozen-encoder
features cached once in a ``FeatureCache``, the normaliser fitted on the training episodes, the one
``Trainer``), reports PE on the held-out episodes and writes ``<run_dir>/policy.pt`` (see docs/policies.md).
"""

from __future__ import annotations

import logging
import time
from typing import Any

from omegaconf import DictConfig, OmegaConf

from r900ssl.cli import check_run_folder, record_hydra_files
from r900ssl.io import atomic_write_json, atomic_write_text, to_plain
from r900ssl.resolvers import run_dir_of

log = logging.getLogger("r900ssl.train_policy")

# Keys of r900ssl/configs/encoder/<name>.yaml that are not build_encoder keyword arguments.
_ENCODER_META_KEYS = ("name", "pretrained", "smoke", "checkpoint", "freeze")


def merge_encoder_spec(policy_encoder: dict[str, Any] | None, override: dict[str, Any] | None) -> dict[str, Any]:
    """The policy's own encoder node, with the top-level ``encoder`` group / overrides applied.

    ``encoder=<name>`` (a r900ssl/configs/encoder file) replaces name and build arguments; ``encoder.checkpoint``
    (or the file's ``pretrained``) and ``encoder.freeze`` replace those when not null.
    """
    spec = dict(policy_encoder or {})
    override = dict(override or {})
    if override.get("name"):
        spec["name"] = override["name"]
        spec["kwargs"] = {k: v for k, v in override.items() if k not in _ENCODER_META_KEYS and v is not None}
    checkpoint = override.get("checkpoint") or override.get("pretrained")
    if checkpoint:
        spec["checkpoint"] = str(checkpoint)
    if override.get("freeze") is not None:
        spec["freeze"] = bool(override["freeze"])
    return spec


def build_from_config(cfg: DictConfig | dict):
    """(policy, train set, validation set or None, info) from a composed ``train_policy`` config."""
    from r900ssl.policies import build_policy, load_all
    from r900ssl.policies.dataset import read_demo_episodes
    from r900ssl.policies.fitting import prepare_training_data

    cfg = OmegaConf.create(cfg) if not isinstance(cfg, DictConfig) else cfg
    policy_cfg = OmegaConf.to_container(cfg.policy, resolve=True)
    name = policy_cfg.pop("name")
    policy_cfg.pop("train", None)
    enc_override = OmegaConf.to_container(cfg.encoder, resolve=True) if cfg.get("encoder") is not None else None
    policy_cfg["encoder"] = merge_encoder_spec(policy_cfg.get("encoder"), enc_override)
    head = load_all().get(name)
    if head.config_class is not None:  # a bad option fails in one line before the demonstrations are read
        head.config_class.from_dict(policy_cfg)
    data = cfg.data
    episodes = OmegaConf.to_container(data.episodes) if OmegaConf.is_list(data.episodes) else str(data.episodes)
    fmt, keys = data_format(cfg)
    # The heads' action and proprio widths come from the data (the simulator's 5, or another robot's).
    demos = read_demo_episodes(episodes, only_success=bool(data.only_success), fmt=fmt, keys=keys)
    policy_cfg.update(action_dim=int(demos[0].actions.shape[-1]), proprio_dim=int(demos[0].proprio.shape[-1]))
    policy = build_policy(name, **policy_cfg)
    train_set, val_set, info = prepare_training_data(policy, demos, demo_options(cfg))
    return policy, train_set, val_set, info


def demo_options(cfg: DictConfig):
    """The ``data`` and ``features`` nodes of a ``train_policy`` config as :class:`DemoOptions`."""
    from r900ssl.policies.fitting import DemoOptions

    data, features = cfg.data, cfg.features
    skip_idle = data.get("skip_idle_steps")
    fmt, keys = data_format(cfg)
    return DemoOptions(
        camera=str(data.camera), image_size=data.image_size, only_success=bool(data.only_success),
        skip_idle=None if skip_idle is None else bool(skip_idle), until_success=bool(data.get("until_success", False)),
        val_fraction=float(data.val_fraction),
        split_seed=int(data.split_seed), max_episodes=data.max_episodes, cache_features=bool(features.cache),
        feature_cache_dir=str(features.cache_dir), feature_batch_size=int(features.batch_size), fmt=fmt, keys=keys)


def data_format(cfg: DictConfig) -> tuple[str, dict[str, Any] | None]:
    """``(data.format, data.keys)`` of a config (``auto`` and no key map when the keys are absent)."""
    data = cfg.get("data") or {}
    keys = data.get("keys")
    keys = OmegaConf.to_container(keys, resolve=True) if OmegaConf.is_config(keys) else keys
    return str(data.get("format") or "auto"), keys


def train(cfg: DictConfig) -> dict[str, Any]:
    """Train as configured; returns the summary written to ``<run_dir>/train_summary.json``."""
    from r900ssl.engine.trainer import TrainerConfig, seed_everything
    from r900ssl.policies.fitting import fit_policy
    from r900ssl.policies.pe import evaluate_pe

    seed_everything(int(cfg.seed))
    run_dir = run_dir_of(cfg)
    check_run_folder(run_dir, OmegaConf.to_container(cfg, resolve=True), resume=bool(cfg.trainer.get("resume", True)))
    policy, train_set, val_set, info = build_from_config(cfg)
    log.info("%s: %s | train %s | val %s", cfg.name, type(policy).__name__, train_set,
             f"{len(val_set.episodes)} episodes" if val_set else "none")
    tcfg = TrainerConfig.from_dict(OmegaConf.to_container(cfg.trainer, resolve=True))

    def on_log(step: int, metrics: dict[str, float]) -> dict[str, float] | None:
        every = int(cfg.eval.val_every)
        if val_set is None or every <= 0 or step % every:
            return None
        out = {"val_pe": evaluate_pe(policy, val_set, batch_size=int(cfg.eval.val_batch_size))["pe"]}
        policy.train()
        return out

    run_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(run_dir / "config.yaml", OmegaConf.to_yaml(cfg, resolve=True))
    record_hydra_files()  # Hydra's .hydra/ record, now that the folder is known to be this run's
    t0 = time.perf_counter()
    fit = fit_policy(policy, train_set, tcfg, run_dir, seed=int(cfg.seed), num_workers=int(cfg.data.num_workers),
                     on_log=on_log)
    train_s = time.perf_counter() - t0
    summary: dict[str, Any] = {"name": cfg.name, "policy": policy.name, "steps": int(fit["step"]),
                               "train_s": round(train_s, 2), "data": {**info, "episodes": str(cfg.data.episodes)},
                               "encoder": policy.config.get("encoder"),
                               "last_train_metrics": {k: v for k, v in fit.items() if k != "step"}}
    if val_set is not None:
        summary["val_pe"] = evaluate_pe(policy, val_set, batch_size=int(cfg.eval.val_batch_size))
        log.info("validation PE %.4f (env units; per dim %s)", summary["val_pe"]["pe"],
                 {k: round(v, 4) for k, v in summary["val_pe"]["per_dim"].items()})
    meta = {"run_dir": str(run_dir), "steps": summary["steps"], "data_image_size": info["frame_size"],
            "episodes": str(cfg.data.episodes), "val_pe": summary.get("val_pe", {}).get("pe"),
            "camera": cfg.data.camera, "split_seed": int(cfg.data.split_seed), "only_success": bool(cfg.data.only_success),
            "data_format": data_format(cfg)[0], "data_keys": data_format(cfg)[1],
            "val_fraction": float(cfg.data.val_fraction)}
    summary["policy_path"] = str(policy.save(run_dir / "policy.pt", meta=meta))
    atomic_write_json(run_dir / "train_summary.json", to_plain(summary), sort_keys=False)
    log.info("policy written to %s (%d steps)", summary["policy_path"], summary["steps"])
    return summary
