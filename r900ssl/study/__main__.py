"""``python -m r900ssl.study +study=<name> [overrides]``: run a whole study, resumably, and write its report.

>>> # python -m r900ssl.study +study=quickstart                  # the 15-minute CPU study
>>> # python -m r900ssl.study +study=quickstart dry_run=true     # list the steps and their state
>>> # python -m r900ssl.study +study=paper_table4 imagenet_weights.moco_v3=/ckpt/mocov3_vits.pth
"""

from __future__ import annotations

from omegaconf import DictConfig

from r900ssl.cli import entry_point


@entry_point("study")
def main(cfg: DictConfig) -> None:
    from r900ssl.study.run import run_study

    run_study(cfg)


if __name__ == "__main__":
    main()
