# @package _global_
# CPU smoke run of any cell in about a minute: tiny encoder (encoder.smoke), the objective's *_smoke.yaml
# sizes, synthetic frames unless frames.shards is given, a few dozen steps of the cell's optimiser.
smoke: true  # swap in encoder.smoke and configs/objective/<name>_smoke.yaml
frames:
  synthetic: true  # in-memory frames when no shards are given
  synthetic_frames: 256  # distinct synthetic frames
  synthetic_size: 64  # px
trainer:
  max_steps: 40  # steps
  batch_size: 16  # global batch
  optimizer: ${recipe.optimizer}  # the cell's optimiser
  lr: ${recipe.smoke_lr}  # a learning rate that moves the weights in 40 steps (the recipe's 1e-5 would not)
  betas: ${recipe.betas}  # Adam(W) betas
  momentum: ${recipe.momentum}  # LARS / SGD momentum
  weight_decay: ${recipe.weight_decay}  # the cell's weight decay
  weight_decay_end: ${recipe.weight_decay_end}  # the cell's weight-decay schedule
  warmup_steps: 5  # linear warm-up steps
  schedule: cosine  # cosine | constant
  min_lr: 0.0  # end of the cosine
  grad_clip: ${recipe.grad_clip}  # the cell's clipping
  precision: fp32  # bf16 autocast is slower than fp32 on most CPUs
  compile: false  # no torch.compile (its warm-up would dominate)
  ckpt_every: 20  # steps between checkpoints
  log_every: 5  # steps per log row
  seed: ${seed}  # global seed
  device: ${device}  # auto | cpu | cuda
  num_workers: 0  # loader workers (the 2-core CI machine: decode in the main process)
  resume: true  # continue from run_dir/checkpoints/last.pt
  find_unused_parameters: false  # DDP setting
  sync_batchnorm: false  # no SyncBatchNorm on CPU
  progress: true  # tqdm bar
logger:
  wandb:
    mode: disabled  # no wandb files for a smoke run (logger.wandb.mode=offline to get them)
