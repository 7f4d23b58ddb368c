# @package _global_
# MoCo v3 ViT-S/16 on 700,000 random-exploration frames (R900 Sec. IV-C); recipe: r900ssl/configs/recipe/moco_vit.yaml.
defaults:
  - override /recipe: moco_vit
  - override /encoder: vit_small
  - override /objective: moco_v3
  - override /vit_heads: moco_v3  # MoCo v3's ViT-S: 12 heads (the vit_small default; also on a ViT chosen on the command line)

name: moco_vits  # run name (run_dir, wandb)
frames:
  num_frames: 700000  # R900 Sec. IV-C: frames for ViT-S/16
