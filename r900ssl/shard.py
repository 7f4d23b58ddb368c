"""``python -m r900ssl.shard input=... output=...``: turn videos, image folders and episode files into
webdataset frame shards (see :mod:`r900ssl.data.sharding` and docs/data.md)."""

from __future__ import annotations

import logging

from omegaconf import DictConfig, OmegaConf

from r900ssl.cli import entry_point
from r900ssl.data.sharding import ShardingRun, ShardSettings, merge_indexes, parse_part
from r900ssl.errors import DataError


def run_from_config(cfg: DictConfig) -> dict:
    config = OmegaConf.to_container(cfg, resolve=True)
    assert isinstance(config, dict)
    config.pop("hydra", None)
    if cfg.merge_only:
        _, num_parts = parse_part(str(cfg.part))
        merged = merge_indexes(cfg.output, num_parts, config)
        if merged is None:
            raise DataError(f"output {cfg.output!r}: not every one of the {num_parts} parts has finished")
        return merged
    settings = ShardSettings(
        stride=cfg.stride,
        resize=cfg.resize,
        jpeg_quality=cfg.jpeg_quality,
        frames_per_shard=cfg.frames_per_shard,
        camera=cfg.camera,
    )
    inputs = config["input"]
    run = ShardingRun(
        inputs if isinstance(inputs, list) else str(inputs),
        cfg.output,
        settings,
        workers=cfg.workers,
        part=str(cfg.part),
        strict=cfg.strict,
        verify=cfg.verify,
        config=config,
        progress=cfg.progress,
    )
    return run.run()


@entry_point("shard")
def main(cfg: DictConfig) -> None:
    logging.getLogger("r900ssl").setLevel(logging.INFO)
    index = run_from_config(cfg)
    if "total_frames" in index:
        print(
            f"{index['total_frames']} frames in {len(index['shards'])} shards, "
            f"{len(index['skipped'])} inputs skipped, {len(index.get('truncated', []))} cut videos partly kept "
            f"-> {cfg.output}/index.json"
        )
    else:
        print(
            f"part {index['part']}/{index['num_parts']}: {len(index['shards'])} shards done; "
            "index.json is written when every part has finished"
        )


if __name__ == "__main__":
    main()
