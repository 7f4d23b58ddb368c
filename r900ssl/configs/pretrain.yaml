# python -m r900ssl.pretrain +experiment=<objective>_<arch>: self-supervised pre-training on frame shards
# (R900 Sec. IV-C), then export of the trained backbone. Cells: r900ssl/configs/experiment/ (docs/pretrain.md).
# Composition order: this file, encoder, vit_heads, objective, recipe, trainer, smoke (by the trainer choice), then
# the experiment cell (+experiment= is appended last), then command-line values.
defaults:
  - _self_
  - encoder: vit_small  # r900ssl/configs/encoder/<name>.yaml
  - vit_heads: null  # r900ssl/configs/vit_heads/<name>.yaml: timm (6) | moco_v3 (12); the cell's ViT-S head count
  - objective: moco_v3  # r900ssl/configs/objective/<name>.yaml: mae | moco_v3 | dino
  - recipe: moco_vit  # r900ssl/configs/recipe/<name>.yaml: the optimisation recipe (the `recipe` node) trainers read
  - trainer: default  # r900ssl/configs/trainer/<name>.yaml: default (the cell's paper recipe) | cpu_smoke
  - optional smoke: ${trainer}  # r900ssl/configs/smoke/<trainer>.yaml: cpu_smoke's tiny encoder, heads, crops, frames
  - override hydra/job_logging: r900  # r900ssl/configs/hydra/job_logging/r900.yaml: the console, no library chatter

name: pretrain_${objective.name}_${encoder.name}  # run name; each experiment sets its own (e.g. moco_vits)
run_dir: ${hydra:runtime.output_dir}  # checkpoints + logs = Hydra's output dir (hydra.run.dir below); rerunning the same command resumes here
export: ${run_dir}/encoder.pt  # trained backbone: plain timm state_dict + <export>.json metadata
seed: 0  # global seed (rank r uses seed + r); also seeds views and the loader
device: auto  # auto | cpu | cuda

frames:
  shards: null  # frame shards: a directory, brace pattern or list (python -m r900ssl.shard writes them)
  synthetic: false  # no shards: in-memory synthetic frames (coloured squares), for smoke runs and benchmarks
  synthetic_frames: 1024  # distinct synthetic frames kept in memory
  synthetic_size: 128  # px, square synthetic frames
  num_frames: 700000  # frames of the paper's pre-training set for this cell (Sec. IV-C); max_steps derive from it
  shuffle: 1000  # loader shuffle buffer (samples)
  resampled: true  # endless random shard draws per stream (no epoch ends; safe with fewer shards than streams)
  prefetch_factor: null  # batches each loader worker prepares ahead; null = torch's default

views:  # keyword arguments of r900ssl.data.views.build_views for the objective's recipe (experiments add more)
  photometric: auto  # where colour jitter/grayscale/blur/solarize run: batch (training device) | cpu (loader, OpenCV uint8) | auto (cpu when training on the CPU, else batch; logged)
  device: ${trainer.device}  # the training device photometric=auto decides on

knn:  # after training: k-NN accuracy of the exported encoder vs a random one (BatchNorm stats re-estimated) on frames with known cube bins
  enabled: false  # run it (adds a few seconds with squares, ~1 min with sim frames on a CPU)
  source: squares  # squares (synthetic) | sim (r900ssl/StackTwoLayer-v0 renders)
  grid: 3  # grid x grid position bins = classes
  train: 270  # labelled training frames
  test: 135  # labelled test frames
  k: 20  # neighbours

logger:
  wandb:
    mode: offline  # offline (files in run_dir/wandb; `wandb sync` later) | online | disabled
    project: r900ssl  # wandb project
    entity: null  # wandb team or user; null = your default
    name: ${name}  # run name in the wandb UI
    tags: []  # free-form tags

plugins: []  # modules imported first: outside code that registers objectives, heads, encoders (docs/extending.md)

hydra:
  output_subdir: null  # Hydra writes no .hydra/ before the checks; the run writes it once it has started cleanly (r900ssl.cli.record_hydra_files)
  run:
    dir: ${r900.run_dir:runs/pretrain/${name}-${hydra:runtime.choices.trainer}}  # the run folder; run_dir=X or hydra.run.dir=X moves it
  sweep:
    dir: runs/pretrain/multirun  # -m: every job's run folder is a sub-folder of this one
    subdir: ${hydra.job.num}_${name}-${hydra:runtime.choices.trainer}  # e.g. 0_moco_r18-cpu_smoke; same command, same folders
  job:
    chdir: false  # relative paths resolve against the directory the command was started in
