"""``python -m r900ssl.pretrain +experiment=moco_vits``: self-supervised pre-training of one encoder.

Builds the encoder (``r900ssl.encoders``), wraps it in the objective (``r900ssl.objectives``), streams
frames from shards through the objective's view recipe (``r900ssl.data``), trains with the one
``Trainer`` (``r900ssl.engine``) and exports the backbone with ``save_encoder`` (R900 Sec. IV-C).

    python -m r900ssl.pretrain +experiment=moco_vits frames.shards=data/shards      # the paper's best cell
    python -m r900ssl.pretrain +experiment=moco_vits trainer=cpu_smoke               # ~1 min on a CPU
    torchrun --nproc_per_node 8 -m r900ssl.pretrain +experiment=dino_vits frames.shards=...
    python -m r900ssl.pretrain -m +experiment=moco_vits,moco_r18 hydra/launcher=slurm frames.shards=...

Rerunning the same command resumes from ``run_dir/checkpoints/last.pt``. After SIGTERM/SIGUSR1/SIGUSR2
(SLURM preemption) the run saves and exits with status 75 so that the job can be requeued; after Ctrl-C (SIGINT)
it saves and exits with status 130.
"""

from __future__ import annotations

import hashlib
import json
import logging
import sys
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf

from r900ssl.cli import check_run_folder, entry_point, record_hydra_files
from r900ssl.engine import dist
from r900ssl.engine.logging import RunLogger, WandbConfig
from r900ssl.engine.trainer import Trainer, TrainerConfig, TrainingPreempted, resolve_device, seed_everything
from r900ssl.errors import ConfigError
from r900ssl.io import atomic_write_json, atomic_write_text, to_plain
from r900ssl.objectives import load_all as load_objectives
from r900ssl.resolvers import run_dir_of

load_objectives()  # each objective stores its config schema (objective/<name>_schema), which its YAML starts from

log = logging.getLogger("r900ssl.pretrain")

# Keys of the composed config that decide what is trained (the config hash in the export's metadata).
HASHED_KEYS = ("encoder", "objective", "trainer", "frames", "views", "recipe", "seed")


def effective_config(cfg: DictConfig) -> DictConfig:
    """The config as run: resolved (recipe steps, trainer interpolations) and without Hydra's own node, so the
    saved copy is the truth. Everything else, trainer=cpu_smoke's swaps included, Hydra has composed."""
    values = OmegaConf.to_container(cfg, resolve=True)
    values.pop("hydra", None)
    return OmegaConf.create(values)


def config_hash(cfg: DictConfig) -> str:
    picked = {
        k: OmegaConf.to_container(cfg[k]) if OmegaConf.is_config(cfg[k]) else cfg[k]
        for k in HASHED_KEYS
        if k in cfg
    }
    return hashlib.sha256(json.dumps(picked, sort_keys=True, default=str).encode()).hexdigest()[:16]


def build_model(cfg: DictConfig):
    """(encoder, objective) from ``cfg.encoder`` and ``cfg.objective``."""
    from r900ssl.encoders import build_encoder
    from r900ssl.objectives import build_objective

    enc_cfg = {
        k: v
        for k, v in OmegaConf.to_container(cfg.encoder).items()
        if k not in ("name", "smoke", "pretrained")
    }
    encoder = build_encoder(cfg.encoder.name, pretrained=cfg.encoder.get("pretrained"), **enc_cfg)
    obj_cfg = OmegaConf.to_container(cfg.objective)
    objective = build_objective(obj_cfg.pop("name"), encoder, **obj_cfg)
    return encoder, objective


def per_rank_batch(global_batch: int) -> int:
    world = dist.world_size()
    if global_batch % world:
        raise ConfigError(f"trainer.batch_size {global_batch} is not divisible by the {world} processes")
    return global_batch // world


def build_data(cfg: DictConfig, cpu_transform, batch_size: int):
    """A resumable batch factory ``data(position)``: frame shards, or synthetic frames without shards."""
    frames = cfg.frames
    if frames.shards:
        from r900ssl.data.loader import make_frame_loader

        loader = make_frame_loader(
            frames.shards if isinstance(frames.shards, str) else list(frames.shards),
            cpu_transform,
            batch_size,
            shuffle=int(frames.shuffle),
            num_workers=int(cfg.trainer.num_workers),
            resampled=bool(frames.resampled),
            seed=int(cfg.seed),
            drop_last=True,
            pin_memory=torch.cuda.is_available(),
            prefetch_factor=frames.prefetch_factor,
        )

        def shard_batches(position: int):
            # The loader's streams are a pure function of (seed, rank, worker): a resumed run starts
            # at batch ``position`` of the same schedule, so it sees what the uninterrupted run would.
            return loader.batches(position)

        return shard_batches, f"shards {frames.shards}"
    if frames.synthetic:
        from r900ssl.data.synthetic import SyntheticFrames

        source = SyntheticFrames(
            cpu_transform,
            batch_size,
            frames=int(frames.synthetic_frames),
            size=int(frames.synthetic_size),
            seed=int(cfg.seed),
        )
        return source, f"synthetic {frames.synthetic_frames} frames of {frames.synthetic_size} px"
    raise ConfigError("no frames: set frames.shards=<shard dir or pattern> or frames.synthetic=true")


def knn_report(cfg: DictConfig, encoder) -> dict[str, float]:
    """k-NN accuracy of the trained encoder and of a randomly initialised twin (``knn.*`` options).

    The twin's BatchNorm statistics are re-estimated on the k-NN training frames (``calibrate_batchnorm``).
    """
    from r900ssl.encoders import build_encoder
    from r900ssl.eval.knn import calibrate_batchnorm, knn_accuracy, labelled_frames

    k = cfg.knn
    size = encoder.image_size
    train = labelled_frames(k.source, int(k.train), image_size=size, grid=int(k.grid), seed=1)
    test = labelled_frames(k.source, int(k.test), image_size=size, grid=int(k.grid), seed=2)
    torch.manual_seed(int(cfg.seed) + 12345)
    enc_cfg = {
        kk: v
        for kk, v in OmegaConf.to_container(cfg.encoder).items()
        if kk not in ("name", "smoke", "pretrained")
    }
    device = next(encoder.parameters()).device
    # The baseline gets BatchNorm statistics of these frames too: only learned weights may make a difference.
    random_encoder = calibrate_batchnorm(build_encoder(cfg.encoder.name, **enc_cfg).to(device), train[0])
    return {
        "knn_trained": knn_accuracy(encoder, *train, *test, k=int(k.k)),
        "knn_random": knn_accuracy(random_encoder, *train, *test, k=int(k.k)),
        "knn_chance": 1.0 / int(k.grid) ** 2,
    }


def final_loss(run_dir: Path, step: int) -> float | None:
    """The loss logged at ``step`` in ``run_dir/metrics.jsonl`` (the trainer always logs its last step)."""
    path = run_dir / "metrics.jsonl"
    if not path.exists():
        return None
    for line in reversed(path.read_text().splitlines()):
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue
        if row.get("step") == step:
            return row.get("loss")
    return None


def finished_export(export: Path, steps: int) -> dict[str, Any] | None:
    """The metadata of an export written after ``steps`` steps, if there is one (a finished run's)."""
    meta_path = Path(f"{export}.json")
    if not (export.exists() and meta_path.exists()):
        return None
    try:
        meta = json.loads(meta_path.read_text()).get("meta", {})
    except (OSError, json.JSONDecodeError, AttributeError):
        return None
    return meta if meta.get("steps") == steps else None


def run(cfg: DictConfig) -> dict[str, Any]:
    """Pre-train and export; returns the final metrics (plus ``export`` and, with ``knn.enabled``, k-NN)."""
    from r900ssl.data.views import build_views

    cfg = effective_config(cfg)
    trainer_cfg = TrainerConfig.from_dict(cfg.trainer)
    run_dir = run_dir_of(cfg)
    dist.init_distributed(resolve_device(trainer_cfg.device), timeout_s=trainer_cfg.dist_timeout_s)
    seed_everything(trainer_cfg.seed)  # same initial weights on every rank (DDP also broadcasts rank 0's)
    check_run_folder(run_dir, OmegaConf.to_container(cfg), resume=trainer_cfg.resume)
    encoder, objective = build_model(cfg)
    cpu_transform, batch_augment = build_views(
        objective.views,
        image_size=encoder.image_size,
        seed=int(cfg.seed) + dist.rank(),  # rank r: views from seed + r, batch augmentation from seed + 1 + r
        **OmegaConf.to_container(cfg.views),
    )
    batch_size = per_rank_batch(trainer_cfg.batch_size)
    data, data_desc = build_data(cfg, cpu_transform, batch_size)
    log.info(
        "pre-training %s (views %s) on %s (%s), %d steps, global batch %d; run_dir %s",
        cfg.objective.name,
        objective.views,
        cfg.encoder.name,
        data_desc,
        trainer_cfg.max_steps,
        trainer_cfg.batch_size,
        run_dir,
    )
    if dist.is_main():  # written once the run has started cleanly (model and data built)
        run_dir.mkdir(parents=True, exist_ok=True)
        text = OmegaConf.to_yaml(cfg)
        config_path = run_dir / "config.yaml"
        if not (config_path.exists() and config_path.read_text() == text):  # a rerun leaves the file alone
            atomic_write_text(config_path, text)
        record_hydra_files()  # Hydra's .hydra/ record, now that the folder is known to be this run's
    logger = RunLogger(run_dir, config=OmegaConf.to_container(cfg), wandb=WandbConfig(**cfg.logger.wandb))
    trainer = Trainer(objective, trainer_cfg, run_dir, data, batch_transform=batch_augment, logger=logger)
    try:
        result = trainer.fit()
    except TrainingPreempted as stop:
        print(f"r900ssl.pretrain: {stop}", file=sys.stderr)
        sys.exit(stop.exit_code)
    exported = objective.export_encoder() if hasattr(objective, "export_encoder") else objective.encoder
    result = {k: v for k, v in result.items()}
    if "loss" not in result:  # no step in this process (a finished run again): the loss logged at the end
        result["loss"] = final_loss(run_dir, trainer.step)
    done = finished_export(Path(cfg.export), trainer.step) if "loss" not in trainer.last_metrics else None
    if done is not None:  # a finished run rerun: nothing to train, nothing to rewrite
        result["export"] = str(cfg.export)
        log.info("already finished: %s (%d steps, final loss %s)", cfg.export, trainer.step, done.get("final_loss"))
    elif dist.is_main():
        from r900ssl.encoders import save_encoder

        meta = {
            "objective": cfg.objective.name,
            "objective_config": objective.config,  # its typed options, as plain values
            "data": data_desc,
            "num_frames": trainer.step * trainer_cfg.batch_size,  # frames seen: steps x global batch
            "schedule_frames": cfg.frames.num_frames,  # the frame count the step schedule was derived from
            "steps": trainer.step,
            "config_hash": config_hash(cfg),
            "experiment": cfg.name,
            "run_dir": str(run_dir),
            "final_loss": result.get("loss"),
        }
        collapse = objective.collapse(trainer.last_metrics)
        if collapse:
            meta["collapse"] = result["collapse"] = collapse
            log.warning("%s; the exported encoder is not a trained one", collapse)
        save_encoder(cfg.export, exported, meta)
        result["export"] = str(cfg.export)
        if cfg.knn.enabled:
            result.update(knn_report(cfg, exported))
            log.info(
                "k-NN on %s bins: trained %.3f, random init %.3f (chance %.3f)",
                cfg.knn.source,
                result["knn_trained"],
                result["knn_random"],
                result["knn_chance"],
            )
            knn = {k: result[k] for k in ("knn_trained", "knn_random", "knn_chance")}
            atomic_write_json(run_dir / "knn.json", to_plain(knn), indent=None)
        skipped = f", {result['skipped_samples']} skipped samples" if "skipped_samples" in result else ""
        log.info("exported %s (%d steps, final loss %s%s)", cfg.export, trainer.step, result.get("loss"), skipped)
    dist.barrier()
    return result


@entry_point("pretrain")
def main(cfg: DictConfig) -> dict[str, Any]:
    return run(cfg)


if __name__ == "__main__":
    main()
