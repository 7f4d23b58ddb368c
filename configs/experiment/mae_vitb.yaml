# @package _global_
# MAE ViT-B/16 on 1,280,000 random-exploration frames (R900 Sec. IV-C).
# Recipe: MAE main_pretrain.py / PRETRAIN.md: 800 epochs, batch 4096, AdamW betas (0.9, 0.95), wd 0.05, 40 warm-up epochs, mask 0.75, normalised-pixel loss;
# learning rate 1e-5 as R900 (its only change to the original recipes).
defaults:
  - override /encoder: vit_base  # configs/encoder/vit_base.yaml
  - override /objective: mae  # configs/objective/mae.yaml

name: mae_vitb  # run name (run_dir, wandb)
frames:
  num_frames: 1280000  # R900 Sec. IV-C: frames for ViT-B/16
recipe:
  epochs: 800  # original recipe's epochs
  batch_size: 4096  # global batch
  max_steps: 249600  # 800 epochs x (1280000 // 4096 = 312 steps)
  warmup_steps: 12480  # 40 warm-up epochs
  optimizer: adamw  # original optimiser
  lr: 1.0e-5  # R900
  smoke_lr: 1.0e-3  # trainer=cpu_smoke only
  betas: [0.9, 0.95]  # Adam(W) betas
  momentum: 0.9  # LARS / SGD momentum
  weight_decay: 0.05  # original weight decay
  weight_decay_end: null  # cosine weight-decay target (null = constant)
  min_lr: 0.0  # end of the cosine
  grad_clip: null  # max gradient norm (null = none)
