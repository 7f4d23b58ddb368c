# @package _global_
# MAE ViT-S/16 on 700,000 random-exploration frames (R900 Sec. IV-C).
# Recipe: MAE main_pretrain.py / PRETRAIN.md: 800 epochs, batch 4096, AdamW betas (0.9, 0.95), wd 0.05, 40 warm-up epochs, mask 0.75, normalised-pixel loss;
# learning rate 1e-5 as R900 (its only change to the original recipes).
defaults:
  - override /encoder: vit_small  # configs/encoder/vit_small.yaml
  - override /objective: mae  # configs/objective/mae.yaml

name: mae_vits  # run name (run_dir, wandb)
encoder:
  num_heads: 6  # MAE released no ViT-S; we use timm's ViT-S (6 heads), as third-party MAE ViT-S weights
frames:
  num_frames: 700000  # R900 Sec. IV-C: frames for ViT-S/16
recipe:
  epochs: 800  # original recipe's epochs
  batch_size: 4096  # global batch
  max_steps: 136000  # 800 epochs x (700000 // 4096 = 170 steps)
  warmup_steps: 6800  # 40 warm-up epochs
  optimizer: adamw  # original optimiser
  lr: 1.0e-5  # R900
  smoke_lr: 1.0e-3  # trainer=cpu_smoke only
  betas: [0.9, 0.95]  # Adam(W) betas
  momentum: 0.9  # LARS / SGD momentum
  weight_decay: 0.05  # original weight decay
  weight_decay_end: null  # cosine weight-decay target (null = constant)
  min_lr: 0.0  # end of the cosine
  grad_clip: null  # max gradient norm (null = none)
