# @package _global_
# DINO ResNet-50 on 700,000 random-exploration frames (R900 Sec. IV-C); recipe: r900ssl/configs/recipe/dino_resnet.yaml.
defaults:
  - override /recipe: dino_resnet
  - override /encoder: resnet50
  - override /objective: dino

name: dino_r50  # run name (run_dir, wandb)
frames:
  num_frames: 700000  # R900 Sec. IV-C: frames for ResNet-50
