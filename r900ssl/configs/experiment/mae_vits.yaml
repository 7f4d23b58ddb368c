# @package _global_
# MAE ViT-S/16 on 700,000 random-exploration frames (R900 Sec. IV-C); recipe: r900ssl/configs/recipe/mae.yaml.
defaults:
  - override /recipe: mae
  - override /encoder: vit_small
  - override /objective: mae
  - override /vit_heads: timm  # MAE released no ViT-S; timm's ViT-S (6 heads), as third-party MAE ViT-S weights

name: mae_vits  # run name (run_dir, wandb)
frames:
  num_frames: 700000  # R900 Sec. IV-C: frames for ViT-S/16
