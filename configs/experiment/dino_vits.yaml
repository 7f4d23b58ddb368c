# @package _global_
# DINO ViT-S/16 on 700,000 random-exploration frames (R900 Sec. IV-C); recipe: configs/recipe/dino_vit.yaml.
defaults:
  - override /recipe: dino_vit
  - override /encoder: vit_small
  - override /objective: dino

name: dino_vits  # run name (run_dir, wandb)
encoder:
  num_heads: 6  # DINO's ViT-S/16 (= timm's vit_small), as its released checkpoints
  drop_path_rate: 0.1  # DINO --drop_path_rate
frames:
  num_frames: 700000  # R900 Sec. IV-C: frames for ViT-S/16
