# Full-scale run: the experiment cell's recipe (the `recipe` node) on GPUs, bf16 autocast.
# Keys and types: r900ssl.engine.trainer.TrainerConfig (stored as trainer/schema; an unknown key fails here).
defaults:
  - schema
  - _self_

max_steps: ${recipe.max_steps}  # optimisation steps (epochs x steps per epoch of the paper's frame count)
batch_size: ${recipe.batch_size}  # global batch, split evenly over the processes
optimizer: ${recipe.optimizer}  # adamw | adam | lars | sgd
lr: ${recipe.lr}  # peak learning rate (R900: 1e-5)
betas: ${recipe.betas}  # Adam(W) betas
momentum: ${recipe.momentum}  # LARS / SGD momentum
weight_decay: ${recipe.weight_decay}  # on weights (not biases / norms)
weight_decay_end: ${recipe.weight_decay_end}  # cosine weight-decay target; null = constant
warmup_steps: ${recipe.warmup_steps}  # linear warm-up steps
schedule: cosine  # cosine | constant after warm-up
min_lr: ${recipe.min_lr}  # learning rate at the end of the cosine
grad_clip: ${recipe.grad_clip}  # max global gradient norm; null = none
precision: bf16  # bf16 autocast on CUDA (fp32 on CPU is faster there: set precision=fp32)
compile: false  # torch.compile the training step (faster on GPU after a warm-up minute)
ckpt_every: 1000  # steps between checkpoints (and at the end / on preemption)
log_every: 50  # steps averaged per log row
seed: ${seed}  # global seed
device: ${device}  # auto | cpu | cuda
num_workers: 8  # loader worker processes per GPU
resume: true  # continue from run_dir/checkpoints/last.pt when it exists
find_unused_parameters: false  # DDP: needed only if some trainable parameter gets no gradient
dist_timeout_s: 600.0  # DDP: seconds a rank waits for the others to join (and for a collective) before it stops with the reason
sync_batchnorm: true  # DDP on CUDA: SyncBatchNorm (MoCo v3 ResNets)
progress: true  # tqdm bar on rank 0
