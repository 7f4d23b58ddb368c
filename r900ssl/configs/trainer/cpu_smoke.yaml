# CPU smoke run of any cell in about a minute: the cell's optimiser for a few dozen fp32 steps on synthetic frames
# (unless frames.shards is given). The choice also selects r900ssl/configs/smoke/cpu_smoke.yaml (pretrain.yaml's
# `smoke: ${trainer}`): the CPU-sized encoder, objective heads and DINO crops.
defaults:
  - default
  - _self_

max_steps: 40  # steps
batch_size: 16  # global batch
lr: ${recipe.smoke_lr}  # a learning rate that moves the weights in 40 steps (the recipe's 1e-5 would not)
warmup_steps: 5  # linear warm-up steps
min_lr: 0.0  # end of the cosine
precision: fp32  # bf16 autocast is slower than fp32 on most CPUs
ckpt_every: 20  # steps between checkpoints
log_every: 5  # steps per log row
num_workers: 0  # loader workers (the 2-core CI machine: decode in the main process)
sync_batchnorm: false  # no SyncBatchNorm on CPU
