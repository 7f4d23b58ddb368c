# @package _global_
# MAE ResNet-18 on 300,000 random-exploration frames (R900 Sec. IV-C); recipe: r900ssl/configs/recipe/mae.yaml.
# NOTE: MAE is defined for ViTs only (masked patch tokens); R900 ran MAE on ViT-S. This cell completes the
# 4 x 3 grid and stops at once with "objective 'mae' needs a ViT encoder" (tested).
defaults:
  - override /recipe: mae
  - override /encoder: resnet18
  - override /objective: mae

name: mae_r18  # run name (run_dir, wandb)
frames:
  num_frames: 300000  # R900 Sec. IV-C: frames for ResNet-18
