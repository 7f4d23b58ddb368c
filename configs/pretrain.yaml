# python -m r900ssl.pretrain +experiment=<objective>_<arch>: self-supervised pre-training on frame shards
# (R900 Sec. IV-C), then export of the trained backbone. Cells: configs/experiment/ (docs/pretrain.md).
# `_self_` comes first so that the trainer choice (e.g. trainer=cpu_smoke) and the experiment override it.
defaults:
  - _self_
  - encoder: vit_small  # configs/encoder/<name>.yaml
  - objective: moco_v3  # configs/objective/<name>.yaml: mae | moco_v3 | dino
  - trainer: default  # configs/trainer/<name>.yaml: default (the cell's paper recipe) | cpu_smoke
  - override hydra/job_logging: stdout  # log to the console (SLURM captures it); run_dir keeps metrics

name: pretrain_${objective.name}_${encoder.name}  # run name; each experiment sets its own (e.g. moco_vits)
run_dir: runs/pretrain/${name}-${hydra:runtime.choices.trainer}  # checkpoints + logs; rerunning the same command resumes here
export: ${run_dir}/encoder.pt  # trained backbone: plain timm state_dict + <export>.json metadata
seed: 0  # global seed (rank r uses seed + r); also seeds views and the loader
device: auto  # auto | cpu | cuda
smoke: false  # true (set by trainer=cpu_smoke): swap in encoder.smoke and objective/<name>_smoke.yaml
smoke_overrides: {}  # config values merged on top when smoke is true (experiments set e.g. DINO's crop sizes)

# The optimisation recipe of the cell (the original paper's, with R900's lr 1e-5); trainer configs read it.
# Defaults here are MoCo v3 ViT-S (the paper's best encoder); every experiment sets all of them.
recipe:
  epochs: 300  # passes over num_frames in the original recipe
  batch_size: 4096  # global batch (all GPUs together)
  max_steps: 51000  # epochs x (num_frames // batch_size) = 300 x 170
  warmup_steps: 6800  # 40 warm-up epochs x 170 steps
  optimizer: adamw  # adamw | adam | lars | sgd
  lr: 1.0e-5  # R900's only change to the original recipes (Sec. IV-C)
  smoke_lr: 1.0e-3  # learning rate trainer=cpu_smoke uses instead (a few dozen steps must move the weights)
  betas: [0.9, 0.999]  # AdamW betas
  momentum: 0.9  # LARS / SGD momentum
  weight_decay: 0.1  # MoCo v3 ViT weight decay
  weight_decay_end: null  # cosine weight-decay target (DINO: 0.4); null = constant
  min_lr: 0.0  # end of the cosine schedule
  grad_clip: null  # max gradient norm (DINO: 3.0); null = no clipping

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

hydra:
  run:
    dir: ${run_dir}  # Hydra's .hydra/ (composed config, overrides) lands in the run folder
  sweep:
    dir: runs/pretrain/multirun  # -m: each job still writes to its own run_dir (from its experiment name)
    subdir: ${hydra.job.num}  # per-job Hydra files
  job:
    chdir: false  # relative paths resolve against the directory the command was started in
