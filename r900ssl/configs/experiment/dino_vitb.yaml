# @package _global_
# DINO ViT-B/16 on 1,280,000 random-exploration frames (R900 Sec. IV-C); recipe: r900ssl/configs/recipe/dino_vit.yaml.
defaults:
  - override /recipe: dino_vit
  - override /encoder: vit_base
  - override /objective: dino

name: dino_vitb  # run name (run_dir, wandb)
frames:
  num_frames: 1280000  # R900 Sec. IV-C: frames for ViT-B/16
