# @package _global_
# DINO ViT-S/16 on 700,000 random-exploration frames (R900 Sec. IV-C).
# Recipe: DINO main_dino.py ViT defaults: 100 epochs, batch 1024, AdamW, wd 0.04 -> 0.4 (cosine), 10 warm-up epochs, clip 3.0, drop-path 0.1, 2 x 224 + 8 x 96 crops;
# learning rate 1e-5 as R900 (its only change to the original recipes).
defaults:
  - override /encoder: vit_small  # configs/encoder/vit_small.yaml
  - override /objective: dino  # configs/objective/dino.yaml

name: dino_vits  # run name (run_dir, wandb)
encoder:
  num_heads: 6  # DINO's ViT-S/16 (= timm's vit_small), as its released checkpoints
  drop_path_rate: 0.1  # DINO --drop_path_rate
objective:
  freeze_last_layer_steps: 683  # DINO --freeze_last_layer 1 epoch = 700,000 // 1024 steps
views:
  n_local: 8  # DINO --local_crops_number
  local_size: 96  # px of the local crops
  global_scale: [0.4, 1.0]  # DINO --global_crops_scale (ViT)
  local_scale: [0.05, 0.4]  # DINO --local_crops_scale (ViT)
frames:
  num_frames: 700000  # R900 Sec. IV-C: frames for ViT-S/16
recipe:
  epochs: 100  # original recipe's epochs
  batch_size: 1024  # global batch
  max_steps: 68300  # 100 epochs x (700000 // 1024 = 683 steps)
  warmup_steps: 6830  # 10 warm-up epochs
  optimizer: adamw  # original optimiser
  lr: 1.0e-5  # R900
  smoke_lr: 1.0e-3  # trainer=cpu_smoke only
  betas: [0.9, 0.999]  # Adam(W) betas
  momentum: 0.9  # LARS / SGD momentum
  weight_decay: 0.04  # original weight decay
  weight_decay_end: 0.4  # cosine weight-decay target (null = constant)
  min_lr: 1.0e-6  # end of the cosine
  grad_clip: 3.0  # max gradient norm (null = none)
smoke_overrides:  # applied with trainer=cpu_smoke: local crops that fit the 64-px smoke frames
  views: {n_local: 2, local_size: 32}  # 2 local crops of 32 px (64-px global crops)
