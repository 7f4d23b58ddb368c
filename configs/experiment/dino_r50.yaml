# @package _global_
# DINO ResNet-50 on 700,000 random-exploration frames (R900 Sec. IV-C).
# Recipe: DINO README ResNet-50 run: SGD, wd 1e-4 constant, global crops (0.14, 1), local crops (0.05, 0.14); main_dino.py defaults otherwise (100 epochs, batch 1024, clip 3.0);
# learning rate 1e-5 as R900 (its only change to the original recipes).
defaults:
  - override /encoder: resnet50  # configs/encoder/resnet50.yaml
  - override /objective: dino  # configs/objective/dino.yaml

name: dino_r50  # run name (run_dir, wandb)
objective:
  freeze_last_layer_steps: 683  # DINO --freeze_last_layer 1 epoch = 700,000 // 1024 steps
views:
  n_local: 8  # DINO --local_crops_number
  local_size: 96  # px of the local crops
  global_scale: [0.14, 1.0]  # DINO README --global_crops_scale for ResNet-50
  local_scale: [0.05, 0.14]  # DINO README --local_crops_scale for ResNet-50
frames:
  num_frames: 700000  # R900 Sec. IV-C: frames for ResNet-50
recipe:
  epochs: 100  # original recipe's epochs
  batch_size: 1024  # global batch
  max_steps: 68300  # 100 epochs x (700000 // 1024 = 683 steps)
  warmup_steps: 6830  # 10 warm-up epochs
  optimizer: sgd  # original optimiser
  lr: 1.0e-5  # R900
  smoke_lr: 3.0e-2  # trainer=cpu_smoke only
  betas: [0.9, 0.999]  # Adam(W) betas
  momentum: 0.9  # LARS / SGD momentum
  weight_decay: 1.0e-4  # original weight decay
  weight_decay_end: 1.0e-4  # cosine weight-decay target (null = constant)
  min_lr: 1.0e-6  # end of the cosine
  grad_clip: 3.0  # max gradient norm (null = none)
smoke_overrides:  # applied with trainer=cpu_smoke: local crops that fit the 64-px smoke frames
  views: {n_local: 2, local_size: 32}  # 2 local crops of 32 px (64-px global crops)
