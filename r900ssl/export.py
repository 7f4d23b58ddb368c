"""``python -m r900ssl.export format=lerobot|robomimic input=EPISODES output=DIR``: r900ssl episodes out.

``format=lerobot`` writes a LeRobot v3.0 dataset folder (parquet + mp4 + meta) that LeRobot's own
``LeRobotDataset`` and visualiser open; ``format=robomimic`` writes one robomimic-layout HDF5 file
(``env_args``, ``demo_<i>``, rewards, dones, ``mask/train`` / ``mask/valid``). See
:mod:`r900ssl.data.export` and docs/data.md.
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig, OmegaConf

from r900ssl.cli import CONFIG_DIR, friendly_errors
from r900ssl.errors import unknown_choice

FORMATS = ("lerobot", "robomimic")


def run_from_config(cfg: DictConfig):
    """Export as configured; returns the written path."""
    from r900ssl.data.export import write_lerobot, write_robomimic

    inputs = OmegaConf.to_container(cfg.input) if OmegaConf.is_list(cfg.input) else str(cfg.input)
    if cfg.format == "lerobot":
        return write_lerobot(inputs, cfg.output, fps=int(cfg.lerobot.fps), cameras=list(cfg.lerobot.cameras),
                             only_success=bool(cfg.only_success), robot_type=str(cfg.lerobot.robot_type),
                             codec=str(cfg.lerobot.codec), overwrite=bool(cfg.overwrite))
    if cfg.format == "robomimic":
        return write_robomimic(inputs, cfg.output, val_fraction=float(cfg.robomimic.val_fraction),
                               split_seed=int(cfg.robomimic.split_seed), only_success=bool(cfg.only_success),
                               overwrite=bool(cfg.overwrite))
    raise unknown_choice("export format", str(cfg.format), FORMATS)


@hydra.main(config_path=CONFIG_DIR, config_name="export", version_base=None)
@friendly_errors
def main(cfg: DictConfig) -> None:
    print(f"{cfg.format} export written to {run_from_config(cfg)}")


if __name__ == "__main__":
    main()
