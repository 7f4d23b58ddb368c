"""``python -m r900ssl.train_policy policy=bc_gmm encoder=<name> data.episodes=<dir>``: train a policy head.

Builds the policy (``r900ssl.policies``: BC-GMM, Diffusion Policy) on its encoder, windows the
demonstrations (``DemoDataset``), fits the action/proprio normaliser on the training episodes, caches
frozen-encoder features once (``FeatureCache``), trains with the one ``Trainer`` (``r900ssl.engine``),
reports PE on the held-out episodes and writes ``<run_dir>/policy.pt`` (see docs/policies.md).

    python -m r900ssl.train_policy policy=bc_gmm encoder=vit_small encoder.checkpoint=runs/pretrain/moco_vits-default/encoder.pt data.episodes=data/demos
    python -m r900ssl.train_policy policy=bc_gmm_tiny data.episodes=data/demos          # CPU smoke run
    python -m r900ssl.train_policy policy=bc_gmm_e2e data.episodes=data/demos           # "BC" of Tab. VII
    python -m r900ssl.train_policy -m policy=bc_gmm_tiny encoder=resnet_tiny,vit_tiny data.episodes=...

Rerunning the same command resumes from ``<run_dir>/checkpoints/last.pt``.
The work is :func:`r900ssl.policies.train.train`.
"""

from __future__ import annotations

import logging
import sys

from omegaconf import DictConfig

from r900ssl.cli import entry_point
from r900ssl.policies import load_all

load_all()  # each head stores its config schema (policy/<name>_schema), which its YAML starts from

log = logging.getLogger("r900ssl.train_policy")


@entry_point("train_policy")
def main(cfg: DictConfig) -> None:
    from r900ssl.engine.trainer import TrainingPreempted
    from r900ssl.policies.train import train

    try:
        train(cfg)
    except TrainingPreempted as stop:
        log.warning("%s", stop)
        sys.exit(stop.exit_code)


if __name__ == "__main__":
    main()
