# @package _global_
# MoCo v3 CONFIG.md ViT recipe: 300 epochs, batch 4096, AdamW, wd 0.1, 40 warm-up epochs, momentum 0.99 (cosine),
# tau 0.2; learning rate 1e-5 as R900 (its only change to the original recipes, Sec. IV-C).
recipe:
  epochs: 300  # passes over frames.num_frames in the original recipe
  warmup_epochs: 40  # linear warm-up epochs
  batch_size: 4096  # global batch (all GPUs together)
  max_steps: ${r900.steps:${recipe.epochs},${frames.num_frames},${recipe.batch_size}}  # epochs x (num_frames // batch)
  warmup_steps: ${r900.steps:${recipe.warmup_epochs},${frames.num_frames},${recipe.batch_size}}  # warm-up epochs x steps per epoch
  optimizer: adamw  # adamw | adam | lars | sgd
  lr: 1.0e-5  # R900's only change to the original recipes (Sec. IV-C)
  smoke_lr: 1.0e-3  # learning rate trainer=cpu_smoke uses instead (a few dozen steps must move the weights)
  betas: [0.9, 0.999]  # Adam(W) betas
  momentum: 0.9  # LARS / SGD momentum
  weight_decay: 0.1  # on weights (not biases / norms)
  weight_decay_end: null  # cosine weight-decay target; null = constant
  min_lr: 0.0  # end of the cosine
  grad_clip: null  # max gradient norm; null = no clipping
