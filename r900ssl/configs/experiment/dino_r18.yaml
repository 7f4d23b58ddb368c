# @package _global_
# DINO ResNet-18 on 300,000 random-exploration frames (R900 Sec. IV-C); recipe: r900ssl/configs/recipe/dino_resnet.yaml.
defaults:
  - override /recipe: dino_resnet
  - override /encoder: resnet18
  - override /objective: dino

name: dino_r18  # run name (run_dir, wandb)
frames:
  num_frames: 300000  # R900 Sec. IV-C: frames for ResNet-18
