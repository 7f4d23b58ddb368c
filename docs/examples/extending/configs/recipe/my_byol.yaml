# @package _global_
# BYOL's optimisation, here with AdamW and R900's learning rate; the trainer reads the `recipe` node.
recipe:
  epochs: 300  # passes over frames.num_frames
  warmup_epochs: 10  # linear warm-up epochs (BYOL: 10)
  batch_size: 4096  # global batch (all GPUs together)
  max_steps: ${r900.steps:${recipe.epochs},${frames.num_frames},${recipe.batch_size}}  # epochs x (num_frames // batch)
  warmup_steps: ${r900.steps:${recipe.warmup_epochs},${frames.num_frames},${recipe.batch_size}}  # warm-up steps
  optimizer: adamw  # adamw | adam | lars | sgd
  lr: 1.0e-5  # R900's learning rate for every objective (Sec. IV-C)
  smoke_lr: 1.0e-3  # learning rate trainer=cpu_smoke uses instead
  betas: [0.9, 0.999]  # Adam(W) betas
  momentum: 0.9  # LARS / SGD momentum
  weight_decay: 0.1  # on weights (not biases / norms)
  weight_decay_end: null  # cosine weight-decay target; null = constant
  min_lr: 0.0  # end of the cosine
  grad_clip: null  # max gradient norm; null = no clipping
