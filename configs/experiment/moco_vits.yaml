# @package _global_
# MoCo v3 ViT-S/16 on 700,000 random-exploration frames (R900 Sec. IV-C); recipe: configs/recipe/moco_vit.yaml.
defaults:
  - override /recipe: moco_vit
  - override /encoder: vit_small
  - override /objective: moco_v3

name: moco_vits  # run name (run_dir, wandb)
encoder:
  num_heads: 12  # MoCo v3's ViT (for ViT-S: 12 heads, not timm's 6)
frames:
  num_frames: 700000  # R900 Sec. IV-C: frames for ViT-S/16
