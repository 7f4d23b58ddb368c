# @package _global_
# MoCo v3 ResNet-50 on 700,000 random-exploration frames (R900 Sec. IV-C).
# Recipe: MoCo v3 main_moco.py ResNet defaults: 100 epochs, batch 4096, LARS, wd 1e-6, 10 warm-up epochs, momentum 0.99 (cosine), tau 1.0;
# learning rate 1e-5 as R900 (its only change to the original recipes).
defaults:
  - override /encoder: resnet50  # configs/encoder/resnet50.yaml
  - override /objective: moco_v3  # configs/objective/moco_v3.yaml

name: moco_r50  # run name (run_dir, wandb)
frames:
  num_frames: 700000  # R900 Sec. IV-C: frames for ResNet-50
recipe:
  epochs: 100  # original recipe's epochs
  batch_size: 4096  # global batch
  max_steps: 17000  # 100 epochs x (700000 // 4096 = 170 steps)
  warmup_steps: 1700  # 10 warm-up epochs
  optimizer: lars  # original optimiser
  lr: 1.0e-5  # R900
  smoke_lr: 1.0  # trainer=cpu_smoke only
  betas: [0.9, 0.999]  # Adam(W) betas
  momentum: 0.9  # LARS / SGD momentum
  weight_decay: 1.0e-6  # original weight decay
  weight_decay_end: null  # cosine weight-decay target (null = constant)
  min_lr: 0.0  # end of the cosine
  grad_clip: null  # max gradient norm (null = none)
