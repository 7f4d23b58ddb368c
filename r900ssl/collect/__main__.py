"""``python -m r900ssl.collect``: Paradigm I staged bootstrapping (see docs/collect.md).

    python -m r900ssl.collect +stage=s1 output=runs/boot     # one stage
    python -m r900ssl.collect output=runs/boot               # the whole `sequence`, in order

Re-running the same command resumes where an interrupted run stopped. The work is
:func:`r900ssl.collect.run.run_collection`.
"""

from __future__ import annotations

import logging

from omegaconf import DictConfig

from r900ssl.cli import entry_point


@entry_point("collect")
def main(cfg: DictConfig) -> None:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    from r900ssl.collect.run import run_collection

    stages = run_collection(cfg)
    for name, st in stages.items():
        print(f"{name}: {st.get('successes', 0)} / {st.get('episodes', 0)} successful ({st.get('phase')})")


if __name__ == "__main__":
    main()
