# @package _global_
# DINO ViT-S/16 on 700,000 random-exploration frames (R900 Sec. IV-C); recipe: r900ssl/configs/recipe/dino_vit.yaml.
defaults:
  - override /recipe: dino_vit
  - override /encoder: vit_small
  - override /objective: dino
  - override /vit_heads: timm  # DINO's ViT-S/16 = timm's vit_small: 6 heads, as its released checkpoints

name: dino_vits  # run name (run_dir, wandb)
frames:
  num_frames: 700000  # R900 Sec. IV-C: frames for ViT-S/16
