# @package _global_
# DINO main_dino.py ViT defaults: 100 epochs, batch 1024, AdamW, wd 0.04 -> 0.4 (cosine), 10 warm-up epochs, clip 3.0,
# drop-path 0.1, 2 x 224 + 8 x 96 crops, last layer frozen for 1 epoch; learning rate 1e-5 as R900.
defaults:
  - moco_vit
  - _self_

recipe:
  epochs: 100  # original recipe's epochs
  warmup_epochs: 10  # linear warm-up epochs
  batch_size: 1024  # global batch
  weight_decay: 0.04  # original weight decay
  weight_decay_end: 0.4  # cosine weight-decay target
  min_lr: 1.0e-6  # end of the cosine
  grad_clip: 3.0  # max gradient norm
encoder:
  drop_path_rate: 0.1  # DINO --drop_path_rate
objective:
  freeze_last_layer_steps: ${r900.steps:1,${frames.num_frames},${recipe.batch_size}}  # --freeze_last_layer 1 epoch
views:
  n_local: 8  # DINO --local_crops_number
  local_size: 96  # px of the local crops
  global_scale: [0.4, 1.0]  # DINO --global_crops_scale (ViT)
  local_scale: [0.05, 0.4]  # DINO --local_crops_scale (ViT)
