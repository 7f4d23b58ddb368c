# python -m r900ssl.collect_report run_dir=<folder>: Tab. I, II, VI and Fig. 5/6 of a collection run (docs/collect.md)
defaults:
  - _self_
  - override hydra/job_logging: r900  # r900ssl/configs/hydra/job_logging/r900.yaml: the console, no library chatter
run_dir: ???  # the collection run folder (the `output` of python -m r900ssl.collect); cost rates come from its config.yaml
figures: true  # also draw fig5_<stage>.png and fig6_composition.png (false: the tables and collection.json only)

plugins: []  # modules imported first: outside code that registers objectives, heads, encoders (docs/extending.md)

hydra:
  output_subdir: null  # no .hydra/ folder: the report goes into run_dir/report
  run:
    dir: .  # do not create outputs/<date>/ folders
