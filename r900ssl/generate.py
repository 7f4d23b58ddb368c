"""``python -m r900ssl.generate task=<task> actor=<actor> episodes=N out=DIR``: simulated datasets.

Scripted-expert demonstrations and random-action episodes of the stacking tasks (episode files), or
random planar-pushing video straight into frame shards; see :mod:`r900ssl.sim.generate` and docs/sim.md.
"""

from __future__ import annotations

import json

from omegaconf import DictConfig, OmegaConf

from r900ssl.cli import entry_point


@entry_point("generate")
def main(cfg: DictConfig) -> None:
    from r900ssl.sim.generate import generate

    summary = generate(OmegaConf.to_container(cfg, resolve=True))
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
