"""``python -m r900ssl.export format=lerobot|robomimic input=EPISODES output=DIR``: r900ssl episodes out.

``format=lerobot`` writes a LeRobot v3.0 dataset folder (parquet + mp4 + meta) that LeRobot's own
``LeRobotDataset`` and visualiser open; ``format=robomimic`` writes one robomimic-layout HDF5 file
(``env_args``, ``demo_<i>``, rewards, dones, ``mask/train`` / ``mask/valid``). See
:mod:`r900ssl.data.export` and docs/data.md. The work is :func:`r900ssl.data.export.export_from_config`.
"""

from __future__ import annotations

from omegaconf import DictConfig

from r900ssl.cli import entry_point


@entry_point("export")
def main(cfg: DictConfig) -> None:
    from r900ssl.data.export import export_from_config

    print(f"{cfg.format} export written to {export_from_config(cfg)}")


if __name__ == "__main__":
    main()
