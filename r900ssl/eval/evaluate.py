"""Evaluate one policy (R900 Sec. IV-C) from a composed ``evaluate`` config: PE on held-out
demonstrations and success rates over seeded simulator rollouts (``python -m r900ssl.evaluate``)."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from r900ssl.errors import ConfigError
from r900ssl.resolvers import run_dir_of

log = logging.getLogger("r900ssl.evaluate")


def held_out_episodes(policy, cfg: DictConfig):
    """The PE dataset: ``pe.episodes`` if given, else the training run's validation split."""
    from r900ssl.policies.pe import pe_dataset

    meta = getattr(policy, "checkpoint_meta", {}) or {}
    camera = meta.get("camera", "top")
    # LeRobot / robomimic sources: the key map given here, else the one the policy was trained with.
    data = cfg.get("data") or {}
    keys = data.get("keys")
    keys = OmegaConf.to_container(keys, resolve=True) if OmegaConf.is_config(keys) else keys
    if not keys or not any(v is not None for v in keys.values()):
        keys = meta.get("data_keys")
    fmt = str(data.get("format") or "auto")
    fmt = meta.get("data_format", "auto") if fmt == "auto" and not cfg.pe.episodes else fmt
    if cfg.pe.episodes:
        return pe_dataset(policy, str(cfg.pe.episodes), camera=camera, fmt=fmt, keys=keys)
    if not meta.get("episodes") or not meta.get("val_fraction"):
        return None
    ds = pe_dataset(policy, meta["episodes"], camera=camera, fmt=fmt, keys=keys)
    if meta.get("only_success"):
        ds = ds.subset([i for i, ep in enumerate(ds.episodes) if ep.attrs.get("success", False)])
    _, val = ds.split(float(meta["val_fraction"]), seed=int(meta.get("split_seed", 0)))
    return val


def evaluate(cfg: DictConfig) -> dict[str, Any]:
    """Run the configured evaluation and write the results; returns the results dict.

    Each finished rollout is appended to ``<run_dir>/rollouts.jsonl`` as it ends; rerunning the same
    command after a kill or a failed write runs only the rollouts that are missing."""
    from r900ssl.cli import check_writable, record_hydra_files
    from r900ssl.eval.results import write_results
    from r900ssl.eval.runner import SimRunner
    from r900ssl.policies.base import load_policy
    from r900ssl.policies.pe import evaluate_pe

    task = cfg.task.name
    # null (a Python caller's choice): the folder hydra.run.dir defaults to
    explicit = OmegaConf.is_interpolation(cfg, "run_dir") or cfg.get("run_dir") is not None
    run_dir = run_dir_of(cfg) if explicit else Path(cfg.policy_checkpoint).parent / f"eval_{task}_seed{cfg.seed}"
    check_writable(run_dir, "run_dir")  # before any rollout: the results must have somewhere to go
    policy = load_policy(cfg.policy_checkpoint)
    meta = getattr(policy, "checkpoint_meta", {}) or {}
    results: dict[str, Any] = {"policy": str(cfg.policy_checkpoint), "policy_name": policy.name,
                               "encoder": policy.config.get("encoder"), "task": task}
    if cfg.pe.enabled:
        ds = held_out_episodes(policy, cfg)
        if ds is None:
            log.warning("no held-out demonstrations (set pe.episodes=<dir>): PE skipped")
        else:
            results["pe"] = evaluate_pe(policy, ds, batch_size=int(cfg.pe.batch_size))
            log.info("PE %.4f over %d steps of %d held-out episodes (env units)", results["pe"]["pe"],
                     results["pe"]["n"], len(ds.episodes))
    if cfg.rollouts:
        image_size = cfg.image_size or meta.get("data_image_size") or 128
        runner = SimRunner(
            task=task, n_rollouts=int(cfg.n_rollouts), seed=int(cfg.seed), workers=int(cfg.workers),
            image_size=int(image_size), max_steps=cfg.max_steps,
            video_dir=run_dir / "videos" if cfg.video.save else None, n_videos=int(cfg.video.n),
            env_factory=cfg.env_factory, work_dir=run_dir, start_method=cfg.start_method,
            env_options={k: v for k, v in cfg.task.items() if k != "name"},
            log_path=run_dir / "rollouts.jsonl", camera=str(meta.get("camera") or "top"),
            log_settings={"policy": str(Path(cfg.policy_checkpoint).resolve()), "n_rollouts": int(cfg.n_rollouts),
                          "seed": int(cfg.seed)},
        )
        if runner.log is not None:
            runner.log.finished(runner.starts)  # refuses another evaluation's rollouts.jsonl before the record
        record_hydra_files()  # Hydra's .hydra/ record, now that the folder is known to be this evaluation's
        results["success"] = runner.run(policy)
        for name, rate in results["success"]["metrics"].items():
            if rate is not None:
                log.info("%s %.2f [%.2f, %.2f] (%d/%d)", name, rate["rate"], rate["ci_low"], rate["ci_high"],
                         rate["successes"], rate["trials"])
        for crash in results["success"]["crashed"]:
            log.warning("rollout seed %s crashed: %s", crash["seed"], crash["error"])
    if "pe" not in results and "success" not in results:
        raise ConfigError("nothing to evaluate: pe.enabled and rollouts are both false (or no held-out data)")
    results["config"] = OmegaConf.to_container(cfg, resolve=True)
    paths = write_results(run_dir, results)
    log.info("results: %s", paths["markdown"])
    return results
