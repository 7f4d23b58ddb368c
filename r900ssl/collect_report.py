"""``python -m r900ssl.collect_report run_dir=<folder> [figures=false]``: the report of a collection run.

Writes ``run_dir/report/collect.md`` (paper Tab. I, II, VI), ``fig5_<stage>.png``,
``fig6_composition.png`` and ``run_dir/collection.json`` (:mod:`r900ssl.collect.report`); every
``python -m r900ssl.collect`` run writes it too. See docs/collect.md.
"""

from __future__ import annotations

from omegaconf import DictConfig

from r900ssl.cli import entry_point


@entry_point("collect_report")
def main(cfg: DictConfig) -> None:
    from r900ssl.collect.report import report_run

    print(report_run(cfg.run_dir, figures=bool(cfg.figures)))


if __name__ == "__main__":
    main()
